//! Decoding speed of every reader and of the DVS128 word decoder, and the speed of `evade
//! info`'s statistics pass, in events per second (criterion's throughput), from bytes or
//! events already in memory on one core.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use evade_rigs::dvs128::decode::{Decoder, WRAP_WORD, encode_event_word};
use evade_rigs::recording::aedat4::{self, Compression};
use evade_rigs::recording::{AtomicFile, EventReader, EventWriter, Format, WriteOptions};
use evade_rigs::recording::{aedat2, dat, raw, text};
use evade_rigs::{Event, EventBatch, Polarity, StreamStats};

const N: usize = 2_000_000;

/// A stream like a DVS128's: pseudo-random pixels, 1-3 µs apart.
fn events() -> EventBatch {
    let mut b = EventBatch::with_capacity(N);
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut t = 0i64;
    for _ in 0..N {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        t += 1 + (s % 3) as i64;
        b.events.push(Event::new(
            t,
            (s >> 8) as u16 % 128,
            (s >> 20) as u16 % 128,
            Polarity::from_on(s & 1 == 0),
        ));
    }
    b
}

fn encoded(format: Format, compression: Compression) -> Vec<u8> {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("bench");
    let sink = AtomicFile::create(&path).expect("create");
    let opts = WriteOptions::default();
    let mut w: Box<dyn EventWriter> = match format {
        Format::Aedat2 => Box::new(aedat2::Writer::new(sink, &path, &opts).expect("w")),
        Format::Aedat4 => {
            Box::new(aedat4::Writer::new(sink, &path, &opts, compression).expect("w"))
        }
        Format::Text => Box::new(text::Writer::new(sink, &path)),
        f => {
            drop(sink);
            evade_rigs::recording::create(&path, f, &opts).expect("w")
        }
    };
    let all = events();
    for chunk in all.events.chunks(EventBatch::DEFAULT_CAPACITY) {
        w.write_batch(&EventBatch {
            events: chunk.to_vec(),
            specials: vec![],
        })
        .expect("write");
    }
    w.finish().expect("finish");
    std::fs::read(&path).expect("read")
}

fn drain(mut r: impl EventReader) -> usize {
    let mut b = EventBatch::default();
    let mut n = 0;
    while r.read_batch(&mut b).expect("read") {
        n += b.events.len();
        black_box(&b.events);
    }
    n
}

fn readers(c: &mut Criterion) {
    let path = Path::new("bench");
    let mut g = c.benchmark_group("decode");
    g.throughput(Throughput::Elements(N as u64));
    g.sample_size(20);

    let a2 = encoded(Format::Aedat2, Compression::None);
    g.bench_function("aedat2", |b| {
        b.iter(|| drain(aedat2::Reader::new(&a2[..], path).expect("reader")))
    });
    for (name, comp) in [
        ("aedat4_none", Compression::None),
        ("aedat4_lz4", Compression::Lz4),
        ("aedat4_zstd", Compression::Zstd),
    ] {
        let a4 = encoded(Format::Aedat4, comp);
        g.bench_function(name, |b| {
            b.iter(|| drain(aedat4::Reader::new(&a4[..], path, None).expect("reader")))
        });
    }
    // A real DV recording (DVXplorer, LZ4, 64 KiB blocks, no checksums), when present.
    let real =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/realdata/tonic_sample.aedat4");
    if let Ok(bytes) = std::fs::read(&real) {
        let n = drain(aedat4::Reader::new(&bytes[..], path, None).expect("reader"));
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function("aedat4_lz4_dv_file", |b| {
            b.iter(|| drain(aedat4::Reader::new(&bytes[..], path, None).expect("reader")))
        });
        g.throughput(Throughput::Elements(N as u64));
    }
    // Prophesee: EVT 2.0 and 3.0 `.raw`, DAT; batch by batch, and EVT 2.0 also whole into
    // memory (`read_all`, what a peer's "read the file into an array" does: fresh memory each
    // iteration, so this one measures page faults as much as decoding).
    for (name, format) in [
        ("evt2", Format::Evt2),
        ("evt3", Format::Evt3),
        ("dat", Format::Dat),
    ] {
        let bytes = encoded(format, Compression::None);
        g.bench_function(name, |b| {
            b.iter(|| match format {
                Format::Dat => drain(dat::Reader::new(&bytes[..], path).expect("reader")),
                _ => drain(raw::Reader::new(&bytes[..], path, None).expect("reader")),
            })
        });
        if format == Format::Evt2 {
            g.bench_function("evt2_read_all", |b| {
                b.iter(|| {
                    let mut r = raw::Reader::new(&bytes[..], path, None).expect("reader");
                    let mut all = EventBatch::with_capacity(N);
                    r.read_all(&mut all).expect("read");
                    black_box(all.events.len())
                })
            });
        }
    }
    let txt = encoded(Format::Text, Compression::None);
    g.bench_function("text", |b| {
        b.iter(|| drain(text::Reader::new(&txt[..], path).expect("reader")))
    });

    // The USB word decoder over 4096-byte transfers with a wrap every 16 ms.
    let mut usb = Vec::with_capacity(N * 4);
    for (i, e) in events().events.iter().enumerate() {
        if i % 5000 == 0 {
            usb.extend_from_slice(&WRAP_WORD);
        }
        usb.extend_from_slice(&encode_event_word(
            e.x,
            e.y,
            e.polarity,
            (i % 0x4000) as u16,
        ));
    }
    let mut batch = EventBatch::with_capacity(2048);
    g.bench_function("dvs128_usb_words", |b| {
        b.iter(|| {
            let mut d = Decoder::new();
            let mut n = 0;
            for transfer in usb.chunks(4096) {
                batch.clear();
                d.decode(transfer, &mut batch);
                n += batch.events.len();
            }
            black_box(n)
        })
    });
    g.finish();
}

/// `StreamStats::add` over the stream in batches of the readers' size: at its 1-3 µs spacing
/// the busiest millisecond holds some 500 events; and the same events 20 times denser (about
/// 10,000 in a millisecond), where the window is longer than a batch.
fn statistics(c: &mut Criterion) {
    let mut g = c.benchmark_group("statistics");
    g.throughput(Throughput::Elements(N as u64));
    g.sample_size(20);
    let all = events();
    let mut dense = all.clone();
    for e in &mut dense.events {
        e.t_us /= 20;
    }
    for (name, stream) in [("stream_stats", &all), ("stream_stats_dense", &dense)] {
        let batches: Vec<EventBatch> = stream
            .events
            .chunks(EventBatch::DEFAULT_CAPACITY)
            .map(|c| EventBatch {
                events: c.to_vec(),
                specials: vec![],
            })
            .collect();
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut s = StreamStats::default();
                for batch in &batches {
                    s.add(batch);
                }
                black_box(s.peak_events_per_ms)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, readers, statistics);
criterion_main!(benches);

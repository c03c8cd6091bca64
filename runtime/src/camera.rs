//! One camera's per-event path: time order, the background-activity filter, the rectification
//! table, the SAE (eq. 5) and the tracker bank (eqs. 1-4). The two cameras' paths share
//! nothing between the predictor's ticks, so each runs over its own events in a tight loop.

use evade_rigs::Event;

use crate::bank::{BLOCK, Block, BlockEvent, TrackerBank};
use crate::cells::CellOffsets;
use crate::config::PredictorConfig;
use crate::geometry::{RectifiedRig, Side};
use crate::noise::NoiseFilter;
use crate::predictor::Stats;
use crate::reference::PlainBank;
use crate::resample::{Region, Resampler};
use crate::sae::Sae;
use crate::tracker::Tracker;

/// A camera's trackers: the fast bank ([`TrackerBank`]: blocks, `f32` lanes, lazy decays) or
/// the paper-literal one of the reference predictor ([`PlainBank`]).
#[derive(Clone, Debug)]
// The fast bank's lane snapshot is large; a camera holds one bank for its life.
#[allow(clippy::large_enum_variant)]
pub(crate) enum Bank {
    /// The fast bank.
    Fast(TrackerBank),
    /// The reference bank.
    Plain(PlainBank),
}

impl Bank {
    /// The live trackers, oldest first.
    pub(crate) fn trackers(&self) -> &[Tracker] {
        match self {
            Bank::Fast(b) => b.trackers(),
            Bank::Plain(b) => b.trackers(),
        }
    }

    /// One event (eqs. 1-3, or seeding).
    pub(crate) fn push(&mut self, u: f64, v: f64, t_us: i64) {
        match self {
            Bank::Fast(b) => b.push(u, v, t_us),
            Bank::Plain(b) => b.push(u, v, t_us),
        }
    }

    /// The life cycle (every millisecond).
    pub(crate) fn maintain(&mut self, t_us: i64) {
        match self {
            Bank::Fast(b) => b.maintain(t_us),
            Bank::Plain(b) => b.maintain(t_us),
        }
    }

    /// The trackers that count at `t_us` (section V-A), appended to `out`.
    pub(crate) fn active_into(&mut self, t_us: i64, out: &mut Vec<Tracker>) {
        match self {
            Bank::Fast(b) => out.extend(b.active(t_us).copied()),
            Bank::Plain(b) => b.active_into(t_us, out),
        }
    }

    /// The trackers a counting stereo partner vouches for (see
    /// [`crate::bank::vouched_for`]), appended to `out`.
    pub(crate) fn vouched_for(
        &self,
        t_us: i64,
        partnered: &dyn Fn(&Tracker) -> bool,
        out: &mut Vec<Tracker>,
    ) {
        match self {
            Bank::Fast(b) => b.vouched_for(t_us, partnered, out),
            Bank::Plain(b) => b.vouched_for(t_us, partnered, out),
        }
    }

    /// The first `n` events of a block, in order (the fast bank's vectorised assignment; the
    /// plain bank, which [`CameraPath::run`] feeds event by event and so never meets a block,
    /// would take them one by one, out of the fast path's line).
    #[inline(always)]
    fn push_columns(&mut self, block: &Block, n: usize) {
        match self {
            Bank::Fast(b) => b.push_columns(block, n),
            Bank::Plain(b) => push_plain_columns(b, block, n),
        }
    }
}

/// A block's first `n` events into the plain bank, one by one (not on the fast path).
#[cold]
#[inline(never)]
fn push_plain_columns(bank: &mut PlainBank, block: &Block, n: usize) {
    for l in 0..n.min(BLOCK) {
        bank.push(block.u[l], block.v[l], block.t_us[l]);
    }
}

/// What the table holds for a raw pixel: its rectified position (NaN when it has none), its
/// SAE cell, and the empty cell it also fills ([`Sae::OUTSIDE`] for none; see
/// [`crate::cells::hole_fills`]).
#[derive(Clone, Copy, Debug)]
struct Pixel {
    u: f32,
    v: f32,
    cell: u32,
    fill: u32,
}

/// What became of an event.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Fate {
    /// Older than the camera's previous event: dropped.
    Backwards,
    /// Removed by the background-activity filter.
    Filtered,
    /// Its pixel has no rectified position.
    Outside,
    /// Recorded in the SAE; the tracker bank is to take it.
    Kept(BlockEvent),
}

/// One camera's state.
#[derive(Clone, Debug)]
pub(crate) struct CameraPath {
    side: Side,
    width: usize,
    pixels: Vec<Pixel>,
    filter: NoiseFilter,
    /// The camera's Surface of Active Events.
    pub(crate) sae: Sae,
    /// Where the SAE's cells' events lie on the rectified plane.
    pub(crate) offsets: CellOffsets,
    /// The camera's trackers.
    pub(crate) bank: Bank,
    /// The raw surface and its resampling, instead of `sae`, where
    /// `disparity.resample` is set.
    pub(crate) resampler: Option<Resampler>,
    last_us: i64,
    /// The processor has AVX2 (see [`CameraPath::run`]).
    #[cfg(target_arch = "x86_64")]
    avx2: bool,
}

impl CameraPath {
    /// The `side` camera's path of `geom`, with the fast tracker bank or (`reference`) the
    /// paper-literal one.
    pub(crate) fn new(
        geom: &RectifiedRig,
        side: Side,
        config: &PredictorConfig,
        reference: bool,
    ) -> Self {
        let (w, h) = geom.size();
        let sae = Sae::new(w, h);
        let mut offsets = CellOffsets::new(w, h);
        let mut pixels = Vec::with_capacity(w as usize * h as usize);
        for y in 0..h {
            for x in 0..w {
                pixels.push(match geom.rectify(side, x, y) {
                    Some([u, v]) => Pixel {
                        u,
                        v,
                        cell: sae.cell(u, v),
                        fill: Sae::OUTSIDE,
                    },
                    None => Pixel {
                        u: f32::NAN,
                        v: f32::NAN,
                        cell: Sae::OUTSIDE,
                        fill: Sae::OUTSIDE,
                    },
                });
            }
        }
        let resampler = config
            .disparity
            .resample
            .then(|| Resampler::new(geom, side));
        if config.disparity.fill_holes && resampler.is_none() {
            let cells: Vec<u32> = pixels.iter().map(|p| p.cell).collect();
            let positions: Vec<[f32; 2]> = pixels.iter().map(|p| [p.u, p.v]).collect();
            let fills = crate::cells::hole_fills(&cells, &positions, w as usize, h as usize);
            for (p, fill) in pixels.iter_mut().zip(fills) {
                p.fill = fill;
            }
        }
        for p in &pixels {
            for cell in [p.cell, p.fill] {
                if cell != Sae::OUTSIDE {
                    offsets.add(cell, p.u, p.v);
                }
            }
        }
        CameraPath {
            side,
            width: w as usize,
            pixels,
            filter: NoiseFilter::new(w, h, config.filter.background_window_us),
            sae,
            offsets,
            resampler,
            bank: if reference {
                Bank::Plain(PlainBank::new(&config.tracker, w, h))
            } else {
                Bank::Fast(TrackerBank::new(&config.tracker, w, h))
            },
            last_us: i64::MIN,
            #[cfg(target_arch = "x86_64")]
            avx2: std::arch::is_x86_feature_detected!("avx2"),
        }
    }

    /// The mean offset `rectified − cell` of the SAE's cells within `reach` of `(u, v)`
    /// ([`CellOffsets::mean`]); none for resampled surfaces, whose cells lie exactly where
    /// they stand.
    pub(crate) fn cell_offset(&self, u: f64, v: f64, reach: i64) -> [f64; 2] {
        if self.resampler.is_some() {
            [0.0; 2]
        } else {
            self.offsets.mean(u, v, reach)
        }
    }

    /// Resamples `region` of the surface as of `now` (eq. 7's window `dt_us`) where
    /// `disparity.resample` is set; nothing otherwise (the cell SAE is always current).
    pub(crate) fn resample(&mut self, region: Region, now: i64, dt_us: f64) {
        if let Some(r) = self.resampler.as_mut() {
            r.fill(region, now, dt_us);
        }
    }

    /// Where resampling: the centre of mass of the raw pixels' recent events over the
    /// refinement's window around `(u, v)` ([`Resampler::centroid`]); `None` otherwise.
    pub(crate) fn raw_centroid(
        &self,
        u: f64,
        v: f64,
        reach: i64,
        now: i64,
        dt_us: f64,
    ) -> Option<[f64; 2]> {
        self.resampler.as_ref()?.centroid(u, v, reach, now, dt_us)
    }

    /// The surface eq. 6 matches: the resampled one where `disparity.resample` is set (as of
    /// the last [`CameraPath::resample`]), else the cell SAE.
    pub(crate) fn surface(&self) -> &Sae {
        self.resampler
            .as_ref()
            .map_or(&self.sae, Resampler::surface)
    }

    /// Takes one event up to the tracker bank: time order, filter, rectification, SAE.
    #[inline(always)]
    pub(crate) fn accept(&mut self, e: &Event) -> Fate {
        if e.t_us < self.last_us {
            return Fate::Backwards;
        }
        self.last_us = e.t_us;
        if !self.filter.pass(e.x, e.y, e.t_us) {
            return Fate::Filtered;
        }
        let (x, y) = (e.x as usize, e.y as usize);
        let p = match self.pixels.get(y * self.width + x) {
            Some(p) if x < self.width && !p.u.is_nan() => *p,
            _ => return Fate::Outside,
        };
        if let Some(r) = self.resampler.as_mut() {
            r.record(x, y, e.polarity.is_on(), e.t_us);
        } else {
            self.sae.set(p.cell, e.polarity.is_on(), e.t_us);
            // (`OUTSIDE` records nothing: no branch.)
            self.sae.set(p.fill, e.polarity.is_on(), e.t_us);
        }
        Fate::Kept(BlockEvent {
            u: p.u as f64,
            v: p.v as f64,
            t_us: e.t_us,
        })
    }

    /// Feeds `events` up to the first at or after `until_us` (exclusive) through the whole
    /// per-event path, the tracker bank in blocks; returns how many it took.
    ///
    /// On x86-64 processors with AVX2 the same code runs compiled for AVX2 (eight tracker
    /// lanes per instruction, three-operand forms): chosen at run time, so the binary still
    /// runs on any x86-64. The results are bit-identical (no fused multiply-adds).
    pub(crate) fn run(&mut self, events: &[Event], until_us: i64, stats: &mut Stats) -> usize {
        if let Bank::Plain(_) = self.bank {
            return self.run_plain(events, until_us, stats);
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `run_avx2` needs AVX2 only, and `avx2` is set by run-time detection.
            #[allow(unsafe_code)]
            return unsafe { self.run_avx2(events, until_us, stats) };
        }
        self.run_any(events, until_us, stats)
    }

    /// [`CameraPath::run`] for the reference bank: each event through the whole path and
    /// into the bank at once, no blocks.
    #[inline(never)]
    fn run_plain(&mut self, events: &[Event], until_us: i64, stats: &mut Stats) -> usize {
        let k = self.side.index();
        let mut taken = events.len();
        for (i, e) in events.iter().enumerate() {
            if e.t_us >= until_us {
                taken = i;
                break;
            }
            match self.accept(e) {
                Fate::Kept(b) => self.bank.push(b.u, b.v, b.t_us),
                Fate::Backwards => stats.backwards[k] += 1,
                Fate::Filtered => stats.filtered += 1,
                Fate::Outside => stats.outside += 1,
            }
        }
        stats.events[k] += taken as u64;
        taken
    }

    /// [`CameraPath::run`] compiled for AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn run_avx2(&mut self, events: &[Event], until_us: i64, stats: &mut Stats) -> usize {
        self.run_any(events, until_us, stats)
    }

    /// [`CameraPath::run`] for the instruction set it is compiled for (inlined into each).
    #[inline(always)]
    fn run_any(&mut self, events: &[Event], until_us: i64, stats: &mut Stats) -> usize {
        let mut block = Block::default();
        let mut n = 0;
        let (mut backwards, mut filtered, mut outside) = (0, 0, 0);
        let mut taken = events.len();
        for (i, e) in events.iter().enumerate() {
            if e.t_us >= until_us {
                taken = i;
                break;
            }
            match self.accept(e) {
                Fate::Kept(b) => {
                    block.set(n, &b);
                    n += 1;
                    if n == BLOCK {
                        self.bank.push_columns(&block, BLOCK);
                        n = 0;
                    }
                }
                Fate::Backwards => backwards += 1,
                Fate::Filtered => filtered += 1,
                Fate::Outside => outside += 1,
            }
        }
        self.bank.push_columns(&block, n);
        stats.events[self.side.index()] += taken as u64;
        stats.backwards[self.side.index()] += backwards;
        stats.filtered += filtered;
        stats.outside += outside;
        taken
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use evade_rigs::catalog;
    use evade_rigs::sim::PixelParams;
    use evade_rigs::sim::throw::{self, Aim, ThrowConfig};

    #[test]
    fn the_avx2_path_equals_the_generic_one() {
        let rig = catalog::load_rig("paper").expect("rig");
        let geom = RectifiedRig::new(&rig).expect("geometry");
        let config = PredictorConfig::default();
        let mut ev: [Vec<Event>; 2] = [Vec::new(), Vec::new()];
        let pixel = PixelParams {
            noise_hz: 2.0,
            ..PixelParams::default()
        };
        let hit = ThrowConfig {
            aim: Aim::Hit,
            ..ThrowConfig::default()
        };
        throw::simulate(&rig, &hit, &pixel, 7, &mut |k, e| {
            ev[k].extend_from_slice(e);
            Ok(())
        })
        .expect("sim");
        let mut dispatched = CameraPath::new(&geom, Side::Left, &config, false);
        assert!(
            dispatched.avx2,
            "this test compares the AVX2 path and needs a processor with AVX2"
        );
        let mut generic = CameraPath::new(&geom, Side::Left, &config, false);
        let (mut sa, mut sb) = (Stats::default(), Stats::default());
        let mut trackers_seen = 0;
        // In runs of 1 ms, as between ticks, comparing the banks after each.
        for chunk in ev[0].chunk_by(|a, b| a.t_us / 1000 == b.t_us / 1000) {
            let until = chunk[0].t_us / 1000 * 1000 + 1000;
            assert_eq!(dispatched.run(chunk, until, &mut sa), chunk.len());
            assert_eq!(generic.run_any(chunk, until, &mut sb), chunk.len());
            assert_eq!(dispatched.bank.trackers(), generic.bank.trackers());
            trackers_seen += dispatched.bank.trackers().len();
        }
        assert_eq!(sa, sb);
        assert!(sa.events[0] > 10_000 && trackers_seen > 100, "{sa:?}");
    }
}

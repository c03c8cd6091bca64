//! Fuzzing the latency samples CSV parser (issue 18): mutated valid files and random text
//! either parse or fail with a message naming the file, never panic. Bounded for CI by
//! `EVADE_FUZZ_CASES` (default 1500).

use std::path::Path;

use evade_latency::samples::Samples;
use proptest::prelude::*;

fn cases() -> u32 {
    std::env::var("EVADE_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1500)
}

const VALID: &str = "trial,direction,status,latency_ms,host_send_us,board_edge_us,detect_us,frame_period_ms\n\
0,on,ok,3.5,100,120,3620,\n1,off,ok,4.25,9000,9020,13270,\n2,on,miss,,18000,18020,,\n";

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn mutated_samples_parse_or_fail_cleanly(edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..10)) {
        let mut b = VALID.as_bytes().to_vec();
        for (i, v) in edits {
            let at = i.index(b.len());
            b[at] = v;
        }
        let text = String::from_utf8_lossy(&b);
        match Samples::parse(&text, Path::new("samples.csv")) {
            Ok(s) => prop_assert!(s.latency_ms.iter().all(|v| v.is_finite())),
            Err(e) => prop_assert!(e.to_string().contains("samples.csv")),
        }
    }

    #[test]
    fn random_text_never_panics(text in "[a-z0-9,.\n-]{0,400}") {
        let _ = Samples::parse(&text, Path::new("samples.csv"));
    }
}

//! Fuzzing the predictor configuration loader (issue 18): mutated valid YAML and random
//! values for every key either load or fail with a message, never panic; whatever loads
//! passes validation. Bounded for CI by `EVADE_FUZZ_CASES` (default
//! 1500).

use evade_runtime::PredictorConfig;
use proptest::prelude::*;

fn cases() -> u32 {
    std::env::var("EVADE_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1500)
}

/// Every `section.key` of the configuration.
fn keys() -> Vec<(String, String)> {
    let v = serde_yaml::to_value(PredictorConfig::default()).expect("yaml");
    let mut out = Vec::new();
    for (s, m) in v.as_mapping().expect("map") {
        for (k, _) in m.as_mapping().expect("map") {
            out.push((
                s.as_str().expect("s").to_string(),
                k.as_str().expect("k").to_string(),
            ));
        }
    }
    out
}

fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just(".nan".to_string()),
        Just(".inf".to_string()),
        Just("-.inf".to_string()),
        Just("18446744073709551615".to_string()),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("1e-300".to_string()),
        Just("1e300".to_string()),
        Just("[-10, -5]".to_string()),
        Just("[5, 1]".to_string()),
        Just("null".to_string()),
        Just("[[[[".to_string()),
        any::<f64>().prop_map(|f| format!("{f:e}")),
        any::<i64>().prop_map(|i| i.to_string()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn config_values_load_or_fail_cleanly(edits in prop::collection::vec((any::<prop::sample::Index>(), value()), 1..4)) {
        let keys = keys();
        let mut yaml = String::new();
        for (i, v) in &edits {
            let (s, k) = &keys[i.index(keys.len())];
            yaml.push_str(&format!("{s}:\n  {k}: {v}\n"));
        }
        if let Ok(c) = PredictorConfig::from_yaml(&yaml) {
            prop_assert!(c.validate().is_ok());
        }
    }

    #[test]
    fn random_text_never_panics(text in ".{0,300}") {
        let _ = PredictorConfig::from_yaml(&text);
    }
}

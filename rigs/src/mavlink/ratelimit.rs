//! A rate limit for messages on a narrow link: the first always passes at once, then at most
//! one per interval; what is held back is counted.

/// At most `rate_hz` messages a second, the first at once.
#[derive(Clone, Debug, PartialEq)]
pub struct RateLimit {
    interval_us: f64,
    last_us: Option<f64>,
    held_back: u64,
}

/// The default warning rate, Hz: 20 warnings of ~60 bytes are 1.2 kB/s, a fifth of a 57600-baud
/// telemetry radio.
pub const DEFAULT_WARNING_RATE_HZ: f64 = 20.0;

impl RateLimit {
    /// A limit of `rate_hz` (positive and finite, else `None`).
    pub fn new(rate_hz: f64) -> Option<Self> {
        (rate_hz.is_finite() && rate_hz > 0.0).then(|| RateLimit {
            interval_us: 1e6 / rate_hz,
            last_us: None,
            held_back: 0,
        })
    }

    /// Whether a message at `now_us` may go (and if so, counts it as sent).
    pub fn allow(&mut self, now_us: f64) -> bool {
        match self.last_us {
            Some(last) if now_us - last < self.interval_us => {
                self.held_back += 1;
                false
            }
            _ => {
                self.last_us = Some(now_us);
                true
            }
        }
    }

    /// Messages held back so far.
    pub fn held_back(&self) -> u64 {
        self.held_back
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_passes_then_one_per_interval() {
        let mut r = RateLimit::new(20.0).expect("rate");
        // 169 warnings in 0.38 s (the --realtime flood): 1 + floor(0.38 / 0.05) = 8 pass.
        let passed = (0..169)
            .filter(|&i| r.allow(1e6 + f64::from(i) * 380_000.0 / 168.0))
            .count();
        assert_eq!(passed, 8);
        assert_eq!(r.held_back(), 161);
        assert!(RateLimit::new(0.0).is_none());
        assert!(RateLimit::new(f64::NAN).is_none());
    }
}

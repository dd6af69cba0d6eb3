//! Causal smoothing and differentiation of sampled channels (joint angles, joint
//! rates, base accelerations), each with a known algorithmic delay.
//!
//! - [`FilterKind::Butterworth`]: the paper's low-pass (6th order, 2.5 Hz), designed
//!   as scipy's `butter(..., output="sos")` does (bilinear transform with pre-warping,
//!   conjugate pole pairs ordered away from the unit circle last, the gain in the first
//!   section), run in transposed direct form II. Derivatives are central differences
//!   of its output, one sample late so value, rate and acceleration refer to the same
//!   instant. Delay: the filter's group delay at 0 Hz plus that sample.
//! - [`FilterKind::SavitzkyGolay`]: a quadratic least-squares fit over the last
//!   `2 L + 1` samples, evaluated at the window's centre. Linear phase: the delay is
//!   exactly `L` samples at every frequency.

use nalgebra::{Complex, DMatrix};

/// Which filter, with its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FilterKind {
    /// Low-pass Butterworth of even `order` at `cutoff_hz`.
    Butterworth { order: usize, cutoff_hz: f64 },
    /// Quadratic Savitzky–Golay fit over `half_window_s` either side of the centre, s
    /// (rounded to whole samples at the filter's rate: `2 round(half_window_s rate) + 1`
    /// samples), so the smoothing is the same at any rate.
    SavitzkyGolay { half_window_s: f64 },
}

/// Why a filter cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    #[error("Butterworth order {0}: must be even and between 2 and 12")]
    Order(usize),
    #[error("cut-off {} Hz: must lie between 0 and the Nyquist frequency {} Hz", crate::support::text::Shown(*cutoff_hz), crate::support::text::Shown(*nyquist_hz))]
    Cutoff { cutoff_hz: f64, nyquist_hz: f64 },
    #[error("Savitzky–Golay half window {} s at {} Hz: must be 1 to {MAX_HALF_WINDOW} samples", crate::support::text::Shown(*half_window_s), crate::support::text::Shown(*rate_hz))]
    Window { half_window_s: f64, rate_hz: f64 },
    #[error("sample rate {} Hz: must be positive", crate::support::text::Shown(*.0))]
    Rate(f64),
}

/// Most samples either side of a Savitzky–Golay window's centre.
pub const MAX_HALF_WINDOW: usize = 500;

/// One second-order section `(b0, b1, b2, a1, a2)` with `a0 = 1`.
pub type Section = [f64; 5];

/// Second-order sections of a digital low-pass Butterworth filter of even `order`,
/// cut-off `cutoff_hz`, sampled at `rate_hz`.
pub fn butterworth_sos(order: usize, cutoff_hz: f64, rate_hz: f64) -> Result<Vec<Section>, FilterError> {
    if rate_hz.is_nan() || rate_hz <= 0.0 {
        return Err(FilterError::Rate(rate_hz));
    }
    if !(2..=12).contains(&order) || !order.is_multiple_of(2) {
        return Err(FilterError::Order(order));
    }
    let nyquist_hz = rate_hz / 2.0;
    if cutoff_hz.is_nan() || cutoff_hz <= 0.0 || cutoff_hz >= nyquist_hz {
        return Err(FilterError::Cutoff {
            cutoff_hz,
            nyquist_hz,
        });
    }
    let n = order as f64;
    // Pre-warped analog cut-off for the bilinear transform s = 2 fs (z - 1) / (z + 1),
    // with fs = 2 (frequencies normalised to Nyquist, as scipy does).
    let fs2 = 4.0;
    let warped = fs2 * (std::f64::consts::FRAC_PI_2 * cutoff_hz / nyquist_hz).tan();
    // Upper-half-plane analog poles, then their digital images.
    let mut poles: Vec<Complex<f64>> = (1..=order / 2)
        .map(|k| {
            let angle = std::f64::consts::PI * (2.0 * k as f64 + n - 1.0) / (2.0 * n);
            let p = Complex::new(angle.cos(), angle.sin()) * warped;
            (Complex::new(fs2, 0.0) + p) / (Complex::new(fs2, 0.0) - p)
        })
        .collect();
    // Gain: warped^n / prod(fs2 - p) over all n analog poles (conjugates included).
    let mut denom = Complex::new(1.0, 0.0);
    for k in 1..=order {
        let angle = std::f64::consts::PI * (2.0 * k as f64 + n - 1.0) / (2.0 * n);
        denom *= Complex::new(fs2, 0.0) - Complex::new(angle.cos(), angle.sin()) * warped;
    }
    let gain = warped.powi(order as i32) / denom.re;
    // Farthest from the unit circle first.
    poles.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    Ok(poles
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let g = if i == 0 { gain } else { 1.0 };
            [g, 2.0 * g, g, -2.0 * p.re, p.norm_sqr()]
        })
        .collect())
}

/// Zero-phase filtering of whole records of equal length, in place: the cascade
/// forward from the steady state of the first sample, then backward from the steady
/// state of the last output (as scipy's `sosfiltfilt(..., padtype=None)`). No delay;
/// the magnitude response is squared. Records are filtered [`LANES`] at a time, each
/// exactly as alone.
///
/// # Panics
/// If the records differ in length.
pub fn filtfilt<S: AsMut<[f64]>>(sections: &[Section], records: &mut [S]) {
    let mut state = vec![[[0.0; LANES]; 2]; sections.len()];
    for group in records.chunks_mut(LANES) {
        let lanes = group.len();
        let mut x: [&mut [f64]; LANES] = std::array::from_fn(|_| Default::default());
        for (slot, r) in x.iter_mut().zip(group.iter_mut()) {
            *slot = r.as_mut();
        }
        let n = x[0].len();
        assert!(
            x[..lanes].iter().all(|r| r.len() == n),
            "records of different lengths"
        );
        if n == 0 {
            continue;
        }
        let at = |x: &[&mut [f64]; LANES], k: usize| -> [f64; LANES] {
            std::array::from_fn(|l| if l < lanes { x[l][k] } else { 0.0 })
        };
        for pass in 0..2 {
            let order = |i: usize| if pass == 0 { i } else { n - 1 - i };
            prime_lanes(sections, &mut state, at(&x, order(0)));
            for i in 0..n {
                let k = order(i);
                let y = cascade_lanes(sections, &mut state, at(&x, k));
                for (r, v) in x[..lanes].iter_mut().zip(y) {
                    r[k] = v;
                }
            }
        }
    }
}

/// Records [`filtfilt`] filters side by side (independent recursions keep the
/// pipeline busy).
pub const LANES: usize = 4;

/// [`cascade_step`] on [`LANES`] independent channels.
fn cascade_lanes(sections: &[Section], state: &mut [[[f64; LANES]; 2]], mut u: [f64; LANES]) -> [f64; LANES] {
    for (s, z) in sections.iter().zip(state.iter_mut()) {
        let [b0, b1, b2, a1, a2] = *s;
        for l in 0..LANES {
            let y = b0 * u[l] + z[0][l];
            z[0][l] = b1 * u[l] - a1 * y + z[1][l];
            z[1][l] = b2 * u[l] - a2 * y;
            u[l] = y;
        }
    }
    u
}

/// [`prime_sections`] on [`LANES`] independent channels.
fn prime_lanes(sections: &[Section], state: &mut [[[f64; LANES]; 2]], u: [f64; LANES]) {
    let mut one = vec![[0.0; 2]; sections.len()];
    for l in 0..LANES {
        prime_sections(sections, &mut one, u[l]);
        for (z, o) in state.iter_mut().zip(&one) {
            z[0][l] = o[0];
            z[1][l] = o[1];
        }
    }
}

/// Group delay at 0 Hz of a cascade of sections, samples.
pub fn dc_group_delay(sections: &[Section]) -> f64 {
    sections
        .iter()
        .map(|&[b0, b1, b2, a1, a2]| (b1 + 2.0 * b2) / (b0 + b1 + b2) - (a1 + 2.0 * a2) / (1.0 + a1 + a2))
        .sum()
}

/// Gain at 0 Hz of a cascade of sections.
fn dc_gain(sections: &[Section]) -> f64 {
    sections
        .iter()
        .map(|&[b0, b1, b2, a1, a2]| (b0 + b1 + b2) / (1.0 + a1 + a2))
        .product()
}

/// Savitzky–Golay weights for value, first and second derivative (per sample, per
/// sample^2) at the centre of a `2 half_window + 1` window, quadratic fit; oldest
/// sample first.
pub fn savitzky_golay_weights(half_window: usize) -> [Vec<f64>; 3] {
    let n = 2 * half_window + 1;
    let v = DMatrix::from_fn(n, 3, |r, c| (r as f64 - half_window as f64).powi(c as i32));
    let vt = v.transpose();
    let pinv = (&vt * &v)
        .try_inverse()
        .expect("Vandermonde normal matrix is invertible")
        * vt;
    [
        pinv.row(0).iter().copied().collect(),
        pinv.row(1).iter().copied().collect(),
        pinv.row(2).iter().map(|w| 2.0 * w).collect(),
    ]
}

#[derive(Debug, Clone)]
enum Core {
    Butterworth {
        sections: Vec<Section>,
        /// Two states per section per channel.
        state: Vec<[f64; 2]>,
        /// Last three outputs per channel, newest last.
        history: Vec<[f64; 3]>,
    },
    SavitzkyGolay {
        weights: [Vec<f64>; 3],
        /// The last `window` samples, one row of all channels per sample (time-major,
        /// so a sample is one contiguous write and the weighted sums run across the
        /// channels); `head` is the row of the oldest.
        ring: Vec<f64>,
        head: usize,
    },
}

/// A filter over `channels` parallel signals sampled at a fixed rate; state allocated
/// once, nothing allocated per sample.
#[derive(Debug, Clone)]
pub struct ChannelFilter {
    pub kind: FilterKind,
    channels: usize,
    period_s: f64,
    core: Core,
    primed: bool,
}

impl ChannelFilter {
    pub fn new(kind: FilterKind, channels: usize, rate_hz: f64) -> Result<Self, FilterError> {
        if rate_hz.is_nan() || rate_hz <= 0.0 {
            return Err(FilterError::Rate(rate_hz));
        }
        let core = match kind {
            FilterKind::Butterworth { order, cutoff_hz } => {
                let sections = butterworth_sos(order, cutoff_hz, rate_hz)?;
                let state = vec![[0.0; 2]; sections.len() * channels];
                Core::Butterworth {
                    sections,
                    state,
                    history: vec![[0.0; 3]; channels],
                }
            }
            FilterKind::SavitzkyGolay { half_window_s } => {
                let half_window = (half_window_s * rate_hz).round();
                if !(1.0..=MAX_HALF_WINDOW as f64).contains(&half_window) {
                    return Err(FilterError::Window {
                        half_window_s,
                        rate_hz,
                    });
                }
                let half_window = half_window as usize;
                let weights = savitzky_golay_weights(half_window);
                Core::SavitzkyGolay {
                    ring: vec![0.0; weights[0].len() * channels],
                    weights,
                    head: 0,
                }
            }
        };
        Ok(ChannelFilter {
            kind,
            channels,
            period_s: 1.0 / rate_hz,
            core,
            primed: false,
        })
    }

    pub fn channels(&self) -> usize {
        self.channels
    }

    /// How long after an input sample its filtered value comes out, s (for
    /// Butterworth: at 0 Hz; higher frequencies are delayed differently).
    pub fn delay_s(&self) -> f64 {
        self.delay_samples() * self.period_s
    }

    /// [`Self::delay_s`] in samples.
    pub fn delay_samples(&self) -> f64 {
        match &self.core {
            Core::Butterworth { sections, .. } => dc_group_delay(sections) + 1.0,
            Core::SavitzkyGolay { weights, .. } => ((weights[0].len() - 1) / 2) as f64,
        }
    }

    /// Forgets the past; the next sample primes the filter as if it had been constant.
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// As [`Self::process`], for a caller that needs the value only (the Savitzky–Golay
    /// filter then skips its derivative sums).
    pub fn process_value(
        &mut self,
        x: &[f64],
        value: &mut [f64],
        scratch_rate: &mut [f64],
        scratch_acc: &mut [f64],
    ) {
        if let Core::SavitzkyGolay { weights, ring, head } = &mut self.core {
            let prime = !self.primed;
            self.primed = true;
            ring_push(ring, head, &x[..self.channels], prime);
            weighted_sum(ring, *head, &weights[0], &mut value[..self.channels]);
        } else {
            self.process(x, value, scratch_rate, scratch_acc);
        }
    }

    /// Takes one sample per channel; writes the filtered value and its first and second
    /// time derivatives (unit/s, unit/s^2), all for the instant [`Self::delay_s`] ago.
    pub fn process(&mut self, x: &[f64], value: &mut [f64], rate: &mut [f64], acc: &mut [f64]) {
        debug_assert_eq!(x.len(), self.channels);
        let dt = self.period_s;
        let prime = !self.primed;
        self.primed = true;
        match &mut self.core {
            Core::Butterworth {
                sections,
                state,
                history,
            } => {
                let ns = sections.len();
                for c in 0..self.channels {
                    let st = &mut state[c * ns..(c + 1) * ns];
                    if prime {
                        prime_sections(sections, st, x[c]);
                        history[c] = [x[c] * dc_gain(sections); 3];
                    }
                    let u = cascade_step(sections, st, x[c]);
                    let h = &mut history[c];
                    *h = [h[1], h[2], u];
                    value[c] = h[1];
                    rate[c] = (h[2] - h[0]) / (2.0 * dt);
                    acc[c] = (h[2] - 2.0 * h[1] + h[0]) / (dt * dt);
                }
            }
            Core::SavitzkyGolay { weights, ring, head } => {
                let c = self.channels;
                ring_push(ring, head, &x[..c], prime);
                weighted_sum(ring, *head, &weights[0], &mut value[..c]);
                weighted_sum(ring, *head, &weights[1], &mut rate[..c]);
                weighted_sum(ring, *head, &weights[2], &mut acc[..c]);
                for (r, a) in rate[..c].iter_mut().zip(&mut acc[..c]) {
                    *r /= dt;
                    *a /= dt * dt;
                }
            }
        }
    }
}

/// Writes the sample `x` (one value per channel) over the oldest row of a time-major
/// ring (over every row when `prime`); `head` moves on to the new oldest row.
fn ring_push(ring: &mut [f64], head: &mut usize, x: &[f64], prime: bool) {
    let channels = x.len();
    if prime {
        for row in ring.chunks_exact_mut(channels) {
            row.copy_from_slice(x);
        }
    }
    ring[*head * channels..(*head + 1) * channels].copy_from_slice(x);
    *head = (*head + 1) % (ring.len() / channels);
}

/// `out[c] = sum_k weights[k] sample_k[c]` over the ring's rows, oldest (`head`) first;
/// each channel summed in that order, as a dot product of its window would be.
fn weighted_sum(ring: &[f64], head: usize, weights: &[f64], out: &mut [f64]) {
    let (channels, n) = (out.len(), weights.len());
    out.fill(0.0);
    for (k, w) in weights.iter().enumerate() {
        let row = (head + k) % n;
        for (o, s) in out.iter_mut().zip(&ring[row * channels..(row + 1) * channels]) {
            *o += w * s;
        }
    }
}

/// One sample through a cascade in transposed direct form II; returns its output.
fn cascade_step(sections: &[Section], state: &mut [[f64; 2]], mut u: f64) -> f64 {
    for (s, z) in sections.iter().zip(state.iter_mut()) {
        let [b0, b1, b2, a1, a2] = *s;
        let y = b0 * u + z[0];
        z[0] = b1 * u - a1 * y + z[1];
        z[1] = b2 * u - a2 * y;
        u = y;
    }
    u
}

/// Steady state of a cascade for a constant input `u`.
fn prime_sections(sections: &[Section], state: &mut [[f64; 2]], mut u: f64) {
    for (s, z) in sections.iter().zip(state.iter_mut()) {
        let [b0, b1, b2, a1, a2] = *s;
        let y = u * (b0 + b1 + b2) / (1.0 + a1 + a2);
        z[1] = b2 * u - a2 * y;
        z[0] = b1 * u - a1 * y + z[1];
        u = y;
    }
}

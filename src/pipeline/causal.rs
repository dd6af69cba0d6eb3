//! The live filtering stage: raw kinematics → the filtered [`State`] of the instant
//! the filter's delay ago (angles, rates, accelerations and the base motion), with
//! its warm-up and gap flags.

use ergostream_proto::flags;
use nalgebra::Vector3;

use super::base::{base_from_sensor, base_sensor, Root};
use super::filter::{ChannelFilter, FilterError};
use super::kinematics::RawKinematics;
use super::FilterChoice;
use crate::dynamics::State;
use crate::model::Model;

/// Causal filters on the joint angles, the gyroscope joint rates and the base signals
/// (the root's sensor); state allocated once, nothing allocated per frame.
pub struct CausalFilter {
    angles: ChannelFilter,
    rates: ChannelFilter,
    base: ChannelFilter,
    /// Filter outputs (value, rate, acceleration) per channel.
    angle_out: [Vec<f64>; 3],
    rate_out: [Vec<f64>; 3],
    base_out: [[f64; 6]; 3],
    /// Joint rates from the gyroscope rates (else by differentiating the angles).
    rates_from_gyro: bool,
    /// m
    base_sensor_in_base: Vector3<f64>,
    frames_since_restart: u64,
    /// Frames after a restart until the outputs no longer depend on the priming.
    warm_frames: u64,
    /// Frames until the samples held over a bridged gap have left the filter.
    filled_in_window: u64,
}

impl CausalFilter {
    pub fn new(model: &Model, filter: FilterChoice, rate_hz: f64, root: Root) -> Result<Self, FilterError> {
        let nv = model.nv();
        let angles = ChannelFilter::new(filter.kind, nv, rate_hz)?;
        let delay_samples = angles.delay_samples();
        Ok(CausalFilter {
            angles,
            rates: ChannelFilter::new(filter.kind, nv, rate_hz)?,
            base: ChannelFilter::new(filter.kind, 6, rate_hz)?,
            angle_out: [vec![0.0; nv], vec![0.0; nv], vec![0.0; nv]],
            rate_out: [vec![0.0; nv], vec![0.0; nv], vec![0.0; nv]],
            base_out: [[0.0; 6]; 3],
            rates_from_gyro: filter.rates_from_gyro,
            base_sensor_in_base: base_sensor(model, root).1,
            frames_since_restart: 0,
            warm_frames: (2.0 * delay_samples).ceil() as u64 + 1,
            filled_in_window: 0,
        })
    }

    /// How long after its frame an output describes, samples.
    pub fn delay_samples(&self) -> f64 {
        self.angles.delay_samples()
    }

    /// Forgets the past: the next sample primes the filters as if it had been constant.
    pub fn restart(&mut self) {
        self.angles.reset();
        self.rates.reset();
        self.base.reset();
        self.frames_since_restart = 0;
        self.filled_in_window = 0;
    }

    /// Bridges `gap` lost frames by holding `held`, the last sample.
    pub fn bridge(&mut self, gap: u64, held: &RawKinematics) {
        for _ in 0..gap {
            self.feed(held);
            self.filled_in_window = self.warm_frames;
        }
    }

    /// Takes one frame's raw kinematics; writes the filtered angles, rates,
    /// accelerations and base motion into `out` (its hand load is left alone) and
    /// returns [`flags::WARMING_UP`] and [`flags::GAP_BRIDGED`] as they apply.
    pub fn process(&mut self, input: &RawKinematics, out: &mut State) -> u32 {
        self.feed(input);
        self.frames_since_restart += 1;
        self.filled_in_window = self.filled_in_window.saturating_sub(1);
        let mut filter_flags = 0;
        if self.frames_since_restart < self.warm_frames {
            filter_flags |= flags::WARMING_UP;
        }
        if self.filled_in_window > 0 {
            filter_flags |= flags::GAP_BRIDGED;
        }
        let [v, r, a] = &self.angle_out;
        out.q.copy_from_slice(v);
        if self.rates_from_gyro {
            // The rate filter ran on the gyroscope rates: its value is q', its rate q''.
            let [rv, rr, _] = &self.rate_out;
            out.qd.copy_from_slice(rv);
            out.qdd.copy_from_slice(rr);
        } else {
            out.qd.copy_from_slice(r);
            out.qdd.copy_from_slice(a);
        }
        let [bv, br, _] = &self.base_out;
        out.base = base_from_sensor(
            Vector3::new(bv[0], bv[1], bv[2]),
            Vector3::new(bv[3], bv[4], bv[5]),
            Vector3::new(br[3], br[4], br[5]),
            self.base_sensor_in_base,
        );
        filter_flags
    }

    fn feed(&mut self, input: &RawKinematics) {
        let [v, r, a] = &mut self.angle_out;
        if self.rates_from_gyro {
            // Rates come from the gyroscopes: only the angles' value is needed.
            self.angles.process_value(&input.q, v, r, a);
            let [v, r, a] = &mut self.rate_out;
            self.rates.process(&input.qd, v, r, a);
        } else {
            self.angles.process(&input.q, v, r, a);
        }
        let [v, r, a] = &mut self.base_out;
        self.base.process(&input.base_sensor_in_base, v, r, a);
    }
}

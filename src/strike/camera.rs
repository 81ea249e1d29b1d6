//! The strike's eyes: what a camera gives the strike sequence (its frames'
//! host stamps and the ball's position in its plane), whichever camera it
//! is — the live one (`live_camera`) or the simulated world's
//! (`sim::strike_camera`).

use super::sequence::Observation;
use crate::rig::BallEvent;
use crate::vision::VisionError;

/// A camera the strike sequence is fed from.
pub trait StrikeCamera {
    /// The rig fired a ball: watch it.
    fn on_launch(&mut self, ev: &BallEvent) -> Result<(), VisionError>;
    /// Every frame whose host stamp is at or before `now_s`, in order.
    fn frames_until(&mut self, now_s: f64, out: &mut Vec<Observation>) -> Result<(), VisionError>;
    /// The sequence needs no more frames of this launch.
    fn done(&mut self) {}
    /// The second camera's frames whose host stamp is at or before `now_s`
    /// (its own clock; none without a second camera).
    fn second_frames_until(
        &mut self,
        _now_s: f64,
        _out: &mut Vec<Observation>,
    ) -> Result<(), VisionError> {
        Ok(())
    }
    /// Frames handed out so far, every camera's.
    fn frames(&self) -> u64 {
        0
    }
}

/// A camera whose frames are also handed to a recorder as the sequence
/// takes them: which camera (1, or 2 for the second), and the frames (the
/// strike's `frames.csv`).
pub struct Recorded<'a> {
    inner: &'a mut dyn StrikeCamera,
    record: FrameRecorder<'a>,
}

/// What [`Recorded`] hands each batch of frames to: the camera (1 or 2)
/// and its frames.
pub type FrameRecorder<'a> = Box<dyn FnMut(u8, &[Observation]) + 'a>;

impl<'a> Recorded<'a> {
    pub fn new(inner: &'a mut dyn StrikeCamera, record: FrameRecorder<'a>) -> Self {
        Self { inner, record }
    }
}

impl StrikeCamera for Recorded<'_> {
    fn on_launch(&mut self, ev: &BallEvent) -> Result<(), VisionError> {
        self.inner.on_launch(ev)
    }
    fn frames_until(&mut self, now_s: f64, out: &mut Vec<Observation>) -> Result<(), VisionError> {
        let from = out.len();
        self.inner.frames_until(now_s, out)?;
        (self.record)(1, &out[from..]);
        Ok(())
    }
    fn done(&mut self) {
        self.inner.done();
    }
    fn second_frames_until(
        &mut self,
        now_s: f64,
        out: &mut Vec<Observation>,
    ) -> Result<(), VisionError> {
        let from = out.len();
        self.inner.second_frames_until(now_s, out)?;
        (self.record)(2, &out[from..]);
        Ok(())
    }
    fn frames(&self) -> u64 {
        self.inner.frames()
    }
}

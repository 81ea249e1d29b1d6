//! The console's one webcam, used in turn. A V4L2 camera streams to one
//! reader at a time (a second `VIDIOC_REQBUFS` is refused as busy), and the
//! console has several: the Vision pane's feed, each strike, the
//! calibration steps and the background comparison. The Vision pane's feed
//! holds the camera only while nobody else wants it: the others take their
//! turn ([`CameraTurn::take`]), the feed lets the camera go at its next
//! frame ([`TurnTakingSource`]), and opens it again once every turn is given
//! back. A live folder has no such limit and needs no turns.

use crate::vision::source::FrameSource;
use crate::vision::{Frame, VisionError};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// How long a turn waits for the feed to let the camera go (it lets go at
/// its next frame; a camera that gives none times out on its own).
pub const TURN_WAIT: Duration = Duration::from_secs(6);

#[derive(Debug, Default)]
struct TurnState {
    /// Turns taken and not given back.
    wanted: usize,
    /// The feed has the camera open.
    feed_open: bool,
}

/// Who has the console's webcam: the Vision pane's feed, or a turn.
#[derive(Debug, Clone, Default)]
pub struct CameraTurn(Arc<(Mutex<TurnState>, Condvar)>);

/// A turn with the camera: given back when dropped.
#[derive(Debug)]
pub struct TurnGuard(CameraTurn);

impl Drop for TurnGuard {
    fn drop(&mut self) {
        let mut st = self.0.lock();
        st.wanted = st.wanted.saturating_sub(1);
        self.0 .0 .1.notify_all();
    }
}

impl CameraTurn {
    fn lock(&self) -> MutexGuard<'_, TurnState> {
        self.0 .0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Take a turn: the feed is asked to let the camera go and waited for
    /// (at most `wait`; after it the turn's own open says what holds the
    /// camera). The turn lasts while the guard lives.
    pub fn take(&self, wait: Duration) -> TurnGuard {
        let (_, cv) = &*self.0;
        let mut st = self.lock();
        st.wanted += 1;
        cv.notify_all();
        let deadline = Instant::now() + wait;
        while st.feed_open {
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            st = cv
                .wait_timeout(st, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        TurnGuard(self.clone())
    }

    /// Is a turn wanted or running now?
    pub fn wanted(&self) -> bool {
        self.lock().wanted > 0
    }

    /// Does the feed hold the camera now?
    pub fn feed_open(&self) -> bool {
        self.lock().feed_open
    }

    /// The feed's side: wait until no turn is wanted (or `stop`), then
    /// mark the camera the feed's. False when stopped.
    fn feed_opens(&self, stop: &AtomicBool) -> bool {
        let (_, cv) = &*self.0;
        let mut st = self.lock();
        loop {
            if stop.load(Ordering::Relaxed) {
                return false;
            }
            if st.wanted == 0 {
                st.feed_open = true;
                return true;
            }
            st = cv
                .wait_timeout(st, Duration::from_millis(50))
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// The feed has let the camera go.
    fn feed_closed(&self) {
        let (_, cv) = &*self.0;
        self.lock().feed_open = false;
        cv.notify_all();
    }
}

/// Opens the camera: the source and its epoch (the host's CLOCK_MONOTONIC
/// at the source's time 0, s).
pub type OpenCamera = dyn FnMut() -> Result<(Box<dyn FrameSource + Send>, f64), VisionError> + Send;

/// The Vision pane's camera, held in turn: opened while no turn is wanted,
/// closed (the device let go) before the frame after a turn is wanted, and
/// opened again when every turn is given back. Its frames' times (on the
/// first opening's epoch) and indices run on across the gaps; `stop` ends
/// it.
pub struct TurnTakingSource {
    open: Box<OpenCamera>,
    turn: CameraTurn,
    stop: Arc<AtomicBool>,
    name: String,
    inner: Option<(Box<dyn FrameSource + Send>, f64)>,
    first_epoch_s: Option<f64>,
    index: u64,
}

impl TurnTakingSource {
    pub fn new(
        name: impl Into<String>,
        turn: CameraTurn,
        stop: Arc<AtomicBool>,
        open: impl FnMut() -> Result<(Box<dyn FrameSource + Send>, f64), VisionError> + Send + 'static,
    ) -> Self {
        Self {
            open: Box::new(open),
            turn,
            stop,
            name: name.into(),
            inner: None,
            first_epoch_s: None,
            index: 0,
        }
    }

    fn close(&mut self) {
        if self.inner.take().is_some() {
            self.turn.feed_closed();
        }
    }
}

impl Drop for TurnTakingSource {
    fn drop(&mut self) {
        self.close();
    }
}

impl FrameSource for TurnTakingSource {
    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
        loop {
            if self.stop.load(Ordering::Relaxed) {
                self.close();
                return Ok(None);
            }
            if self.turn.wanted() {
                self.close();
            }
            if self.inner.is_none() {
                if !self.turn.feed_opens(&self.stop) {
                    return Ok(None);
                }
                match (self.open)() {
                    Ok(s) => self.inner = Some(s),
                    Err(e) => {
                        self.turn.feed_closed();
                        return Err(e);
                    }
                }
            }
            let Some((src, epoch_s)) = self.inner.as_mut() else {
                continue;
            };
            let first = *self.first_epoch_s.get_or_insert(*epoch_s);
            let shift_s = *epoch_s - first;
            match src.next_frame() {
                Ok(Some(mut f)) => {
                    f.t_s += shift_s;
                    f.index = self.index;
                    self.index += 1;
                    return Ok(Some(f));
                }
                // A turn wanted while the source waited: its end or error
                // may be the camera being taken; open it again after.
                Ok(None) if self.turn.wanted() => self.close(),
                Err(_) if self.turn.wanted() => self.close(),
                Ok(None) => {
                    self.close();
                    return Ok(None);
                }
                Err(e) => {
                    self.close();
                    return Err(e);
                }
            }
        }
    }

    fn nominal_period_s(&self) -> Option<f64> {
        self.inner.as_ref().and_then(|(s, _)| s.nominal_period_s())
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}

/// A strike's camera with the turn it holds: the camera is dropped (let
/// go) before the turn is given back.
pub struct WithTurn<C> {
    pub camera: C,
    _turn: TurnGuard,
}

impl<C> WithTurn<C> {
    pub fn new(camera: C, turn: TurnGuard) -> Self {
        Self {
            camera,
            _turn: turn,
        }
    }
}

impl<C: crate::strike::camera::StrikeCamera> crate::strike::camera::StrikeCamera for WithTurn<C> {
    fn on_launch(&mut self, ev: &crate::rig::BallEvent) -> Result<(), VisionError> {
        self.camera.on_launch(ev)
    }

    fn frames_until(
        &mut self,
        now_s: f64,
        out: &mut Vec<crate::strike::sequence::Observation>,
    ) -> Result<(), VisionError> {
        self.camera.frames_until(now_s, out)
    }

    fn done(&mut self) {
        self.camera.done()
    }

    fn second_frames_until(
        &mut self,
        now_s: f64,
        out: &mut Vec<crate::strike::sequence::Observation>,
    ) -> Result<(), VisionError> {
        self.camera.second_frames_until(now_s, out)
    }

    fn frames(&self) -> u64 {
        self.camera.frames()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    /// A camera of three frames a second apart per opening, on an epoch
    /// 100 s later at each opening; `open` counts the openings it holds.
    struct FakeCamera {
        open: Arc<AtomicUsize>,
        next: u64,
    }

    impl Drop for FakeCamera {
        fn drop(&mut self) {
            self.open.fetch_sub(1, Ordering::SeqCst);
        }
    }

    impl FrameSource for FakeCamera {
        fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
            std::thread::sleep(Duration::from_millis(5));
            let f = Frame {
                image: opencv::core::Mat::default(),
                t_s: self.next as f64,
                index: self.next,
            };
            self.next += 1;
            Ok(Some(f))
        }

        fn nominal_period_s(&self) -> Option<f64> {
            Some(1.0)
        }

        fn describe(&self) -> String {
            "fake".into()
        }
    }

    fn source(turn: &CameraTurn, open: &Arc<AtomicUsize>) -> TurnTakingSource {
        let opened = Arc::new(AtomicUsize::new(0));
        let o = open.clone();
        TurnTakingSource::new(
            "camera fake",
            turn.clone(),
            Arc::new(AtomicBool::new(false)),
            move || {
                let n = opened.fetch_add(1, Ordering::SeqCst);
                o.fetch_add(1, Ordering::SeqCst);
                let cam = FakeCamera {
                    open: o.clone(),
                    next: 0,
                };
                Ok((
                    Box::new(cam) as Box<dyn FrameSource + Send>,
                    100.0 * n as f64,
                ))
            },
        )
    }

    /// A turn taken while the feed streams: the feed lets the camera go
    /// (no opening is held while the turn lasts), waits, then opens it
    /// again when the turn is given back; its frames' times and indices run
    /// on across the gap.
    #[test]
    fn a_turn_takes_the_camera_from_the_feed_and_gives_it_back() {
        let turn = CameraTurn::default();
        let open = Arc::new(AtomicUsize::new(0));
        let mut src = source(&turn, &open);
        let f0 = src.next_frame().unwrap().unwrap();
        assert_eq!((f0.index, f0.t_s), (0, 0.0));
        assert!(turn.feed_open());
        assert_eq!(open.load(Ordering::SeqCst), 1);
        // The feed reads on its own thread, as the vision worker does.
        let (tx, rx) = crossbeam_channel::unbounded();
        let reader = std::thread::spawn(move || {
            for _ in 0..4 {
                let f = src.next_frame().unwrap().unwrap();
                tx.send((f.index, f.t_s)).unwrap();
            }
        });
        let (i1, _) = rx.recv_timeout(Duration::from_secs(5)).unwrap();
        assert_eq!(i1, 1);
        let guard = turn.take(Duration::from_secs(5));
        assert!(!turn.feed_open(), "the feed still holds the camera");
        assert_eq!(open.load(Ordering::SeqCst), 0, "a camera is still open");
        // No frame while the turn lasts (at most the one read as it came).
        let during: Vec<_> = rx.try_iter().collect();
        std::thread::sleep(Duration::from_millis(100));
        assert!(rx.try_recv().is_err(), "frames during the turn");
        assert!(during.len() <= 1, "{during:?}");
        drop(guard);
        let mut rest = during;
        while rest.len() < 3 {
            rest.push(rx.recv_timeout(Duration::from_secs(5)).unwrap());
        }
        reader.join().unwrap();
        // The source dropped (its reader ended): the camera let go.
        assert_eq!(open.load(Ordering::SeqCst), 0);
        assert!(!turn.feed_open());
        let indices: Vec<u64> = rest.iter().map(|(i, _)| *i).collect();
        assert_eq!(indices, vec![2, 3, 4]);
        // The reopened camera's own times restart at 0 on an epoch 100 s
        // later: on the first epoch they are 100 s on, never back in time.
        let last = rest.last().unwrap().1;
        assert!((100.0..=102.0).contains(&last), "{rest:?}");
        assert!(rest.windows(2).all(|w| w[1].1 > w[0].1), "{rest:?}");
    }

    /// A turn taken while the feed has not the camera returns at once; the
    /// feed does not open the camera while a turn lasts, and stops when
    /// asked while it waits.
    #[test]
    fn the_feed_waits_for_a_turn_and_stops_when_asked() {
        let turn = CameraTurn::default();
        let open = Arc::new(AtomicUsize::new(0));
        let t0 = Instant::now();
        let guard = turn.take(Duration::from_secs(5));
        assert!(t0.elapsed() < Duration::from_secs(1));
        let mut src = source(&turn, &open);
        let stop = Arc::new(AtomicBool::new(false));
        src.stop = stop.clone();
        let reader = std::thread::spawn(move || src.next_frame().map(|f| f.is_some()));
        std::thread::sleep(Duration::from_millis(150));
        assert_eq!(open.load(Ordering::SeqCst), 0, "opened during a turn");
        stop.store(true, Ordering::Relaxed);
        assert!(!reader.join().unwrap().unwrap(), "a frame after the stop");
        assert_eq!(open.load(Ordering::SeqCst), 0);
        drop(guard);
        assert!(!turn.wanted());
    }

    /// A strike's camera is dropped (the device let go) before its turn is
    /// given back, so the feed never opens the camera while it is held.
    #[test]
    fn a_strike_camera_is_let_go_before_its_turn_is_given_back() {
        struct Cam(CameraTurn, Arc<AtomicBool>);
        impl crate::strike::camera::StrikeCamera for Cam {
            fn on_launch(&mut self, _: &crate::rig::BallEvent) -> Result<(), VisionError> {
                Ok(())
            }
            fn frames_until(
                &mut self,
                _: f64,
                _: &mut Vec<crate::strike::sequence::Observation>,
            ) -> Result<(), VisionError> {
                Ok(())
            }
        }
        impl Drop for Cam {
            fn drop(&mut self) {
                self.1.store(self.0.wanted(), Ordering::SeqCst);
            }
        }
        let turn = CameraTurn::default();
        let held_at_drop = Arc::new(AtomicBool::new(false));
        let cam = WithTurn::new(
            Cam(turn.clone(), held_at_drop.clone()),
            turn.take(Duration::from_secs(1)),
        );
        assert!(turn.wanted());
        drop(cam);
        assert!(held_at_drop.load(Ordering::SeqCst));
        assert!(!turn.wanted());
    }
}

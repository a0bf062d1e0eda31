//! The live hub: the live side of each queued or running flight (its frames so far and
//! a broadcast of what happens next) and the events of flights starting and ending.

use super::{Job, encode_telemetry};
use crate::flight::Frame;
use crate::planner::Plan;
use crate::store::FlightStatus;
use crate::world::World;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use time::OffsetDateTime;
use tokio::sync::broadcast;

/// What the live hub broadcasts about one flight.
#[derive(Clone, Debug)]
pub enum LiveEvent {
    /// A telemetry frame, shared by every subscriber.
    Frame(Arc<LiveFrame>),
    /// The flight's status changed.
    Status(FlightStatus),
    /// The flight is finished and its final state is in the store.
    Done,
    /// Frames were lost on the way from the replica flying it (a mirrored flight only):
    /// how many messages went missing.
    Gap(u64),
    /// The stream from the replica flying it was lost (a mirrored flight only); nothing
    /// more will come. The text says why.
    Lost(Arc<str>),
}

/// Capacity of each flight's broadcast channel; a subscriber further behind than this is
/// told how many messages it skipped.
pub const LIVE_CHANNEL_CAPACITY: usize = 512;

/// One frame as the hub broadcasts it: the frame, and its JSON WebSocket message encoded
/// once for all subscribers that want it.
#[derive(Debug)]
pub struct LiveFrame {
    /// The frame.
    pub frame: Frame,
    json: OnceLock<Arc<str>>,
}

impl LiveFrame {
    /// Wrap a frame.
    pub fn new(frame: Frame) -> Self {
        LiveFrame {
            frame,
            json: OnceLock::new(),
        }
    }

    /// The `{"type":"frame",...}` message, encoded on first use.
    pub fn json(&self) -> &Arc<str> {
        self.json.get_or_init(|| frame_message(&self.frame))
    }
}

/// What the hub broadcasts about the set of flights.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum HubEvent {
    /// The flight with this id started flying.
    Running(String),
    /// The flight with this id left the hub (finished, cancelled or given up).
    Ended(String),
}

/// The live side of one queued or running flight.
pub struct LiveFlight {
    frames: Mutex<LiveFrames>,
    pub(super) tx: broadcast::Sender<LiveEvent>,
    pub(super) cancel: AtomicBool,
    plan: Arc<Plan>,
    world: Option<Arc<World>>,
    started_ns: AtomicU64,
    /// The replica flying it, when this is a mirror of a flight flown elsewhere.
    remote: Option<Arc<str>>,
}

struct LiveFrames {
    frames: Vec<Frame>,
    status: FlightStatus,
}

/// How many frames came before a subscription, and the subscription that continues
/// exactly after them. The backlog is not copied: read it in batches with
/// [`LiveFlight::frames_between`], so a late joiner costs a batch, not a flight.
pub struct Attachment {
    /// Status at the moment of attaching.
    pub status: FlightStatus,
    /// Number of frames recorded before attaching (indices `0..backlog`).
    pub backlog: usize,
    /// Everything after.
    pub rx: broadcast::Receiver<LiveEvent>,
}

impl LiveFlight {
    pub(super) fn new(plan: Arc<Plan>, world: Option<Arc<World>>) -> Self {
        let (tx, _) = broadcast::channel(LIVE_CHANNEL_CAPACITY);
        LiveFlight {
            frames: Mutex::new(LiveFrames {
                frames: Vec::new(),
                status: FlightStatus::Queued,
            }),
            tx,
            cancel: AtomicBool::new(false),
            plan,
            world,
            started_ns: AtomicU64::new(0),
            remote: None,
        }
    }

    /// The replica flying it, when this is a mirror of a flight flown elsewhere.
    pub fn remote(&self) -> Option<&str> {
        self.remote.as_deref()
    }

    /// A mirror's frame, as the replica flying it recorded it.
    pub fn mirror_frame(&self, f: &Frame) {
        self.push(f);
    }

    /// A mirror's status change.
    pub fn mirror_status(&self, s: FlightStatus) {
        self.set_status(s);
    }

    /// Tell a mirror's subscribers what happened on the way (`Gap`, `Lost`, `Done`).
    pub fn mirror_event(&self, ev: LiveEvent) {
        let _ = self.tx.send(ev);
    }

    /// The flight's plan.
    pub fn plan(&self) -> &Arc<Plan> {
        &self.plan
    }

    /// The world it flies in, if any (shown on the Foxglove scene channel).
    pub fn world(&self) -> Option<&Arc<World>> {
        self.world.as_ref()
    }

    /// When it started flying (ns since the Unix epoch; 0 while queued).
    pub fn started_ns(&self) -> u64 {
        self.started_ns.load(Ordering::SeqCst)
    }

    /// Current status.
    pub fn status(&self) -> FlightStatus {
        self.lock().status
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, LiveFrames> {
        // a panic while holding the lock only ever interrupts a push; the data stays usable
        self.frames.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub(super) fn push(&self, f: &Frame) {
        let mut g = self.lock();
        g.frames.push(*f);
        if self.tx.receiver_count() > 0 {
            let lf = LiveFrame::new(*f);
            // encode here, on the simulation thread, rather than on an async thread
            lf.json();
            let _ = self.tx.send(LiveEvent::Frame(Arc::new(lf)));
        }
    }

    pub(super) fn set_status(&self, s: FlightStatus) {
        let mut g = self.lock();
        g.status = s;
        let _ = self.tx.send(LiveEvent::Status(s));
    }

    /// Frames so far (for the telemetry endpoint while a flight runs).
    pub fn frames(&self) -> Vec<Frame> {
        self.lock().frames.clone()
    }

    /// Make room for `n` frames at once rather than growing step by step.
    pub(super) fn reserve(&self, n: usize) {
        let mut g = self.lock();
        let more = n.saturating_sub(g.frames.len());
        g.frames.reserve(more);
    }

    /// The stored form of the frames so far, encoded in place: no copy of the flight,
    /// and late subscribers still find the frames until the store has the result.
    pub(super) fn encode(&self) -> Vec<u8> {
        encode_telemetry(&self.lock().frames)
    }

    /// Follow what happens from now on, without the backlog.
    pub fn subscribe(&self) -> broadcast::Receiver<LiveEvent> {
        self.tx.subscribe()
    }

    /// Attach a subscriber: the size of the backlog and the stream that follows it,
    /// with no gap.
    pub fn attach(&self) -> Attachment {
        let g = self.lock();
        Attachment {
            status: g.status,
            backlog: g.frames.len(),
            rx: self.tx.subscribe(),
        }
    }

    /// A copy of the recorded frames with indices in `from..to` (clamped to what exists).
    pub fn frames_between(&self, from: usize, to: usize) -> Vec<Frame> {
        let g = self.lock();
        let to = to.min(g.frames.len());
        g.frames[from.min(to)..to].to_vec()
    }
}

/// Encode a frame as the WebSocket message `{"type":"frame", ...frame fields}`.
pub fn frame_message(f: &Frame) -> Arc<str> {
    let mut v = serde_json::to_value(f).unwrap_or(serde_json::Value::Null);
    if let serde_json::Value::Object(m) = &mut v {
        m.insert("type".into(), "frame".into());
    }
    Arc::from(v.to_string())
}

/// Capacity of the hub's channel of [`HubEvent`]s.
pub const HUB_CHANNEL_CAPACITY: usize = 1024;

/// Live flights of this process by id.
pub struct LiveHub {
    flights: Mutex<HashMap<String, Arc<LiveFlight>>>,
    events: broadcast::Sender<HubEvent>,
}

impl Default for LiveHub {
    fn default() -> Self {
        LiveHub {
            flights: Mutex::new(HashMap::new()),
            events: broadcast::channel(HUB_CHANNEL_CAPACITY).0,
        }
    }
}

impl LiveHub {
    fn map(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<LiveFlight>>> {
        self.flights.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub(super) fn register(&self, job: &Job) -> Arc<LiveFlight> {
        self.map()
            .entry(job.id.clone())
            .or_insert_with(|| {
                let world = job.spec.world.as_ref().map(|w| Arc::new(w.world.clone()));
                Arc::new(LiveFlight::new(job.plan.clone(), world))
            })
            .clone()
    }

    /// Register a mirror of flight `id`, flown by `replica`: the live side of a flight
    /// another replica flies, fed from its stream. The existing entry, and false, when
    /// the flight is live here already (flown here or mirrored).
    pub fn register_mirror(
        &self,
        id: &str,
        replica: &str,
        plan: Arc<Plan>,
        world: Option<Arc<World>>,
    ) -> (Arc<LiveFlight>, bool) {
        let mut map = self.map();
        if let Some(l) = map.get(id) {
            return (l.clone(), false);
        }
        let mut live = LiveFlight::new(plan, world);
        live.remote = Some(Arc::from(replica));
        let live = Arc::new(live);
        map.insert(id.to_string(), live.clone());
        (live, true)
    }

    /// Mark a mirror running (it shows in [`Self::running`] and Foxglove advertises it).
    pub fn mirror_running(&self, id: &str, live: &LiveFlight, started: OffsetDateTime) {
        self.set_running(id, live, started);
    }

    /// Drop a mirror once its stream ended.
    pub fn remove_mirror(&self, id: &str) {
        let is_mirror = self.map().get(id).is_some_and(|l| l.remote.is_some());
        if is_mirror {
            self.remove(id);
        }
    }

    pub(super) fn remove(&self, id: &str) {
        if self.map().remove(id).is_some() {
            let _ = self.events.send(HubEvent::Ended(id.to_string()));
        }
    }

    pub(super) fn set_running(&self, id: &str, live: &LiveFlight, started: OffsetDateTime) {
        let ns = u64::try_from(started.unix_timestamp_nanos()).unwrap_or(0);
        live.started_ns.store(ns, Ordering::SeqCst);
        live.set_status(FlightStatus::Running);
        let _ = self.events.send(HubEvent::Running(id.to_string()));
    }

    /// Follow flights starting and ending. Subscribe before reading [`Self::running`] so
    /// nothing falls between the two.
    pub fn subscribe(&self) -> broadcast::Receiver<HubEvent> {
        self.events.subscribe()
    }

    /// The flights flying now, by id.
    pub fn running(&self) -> Vec<(String, Arc<LiveFlight>)> {
        let mut v: Vec<_> = self
            .map()
            .iter()
            .filter(|(_, l)| l.status() == FlightStatus::Running)
            .map(|(k, l)| (k.clone(), l.clone()))
            .collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// The live flight with this id, if it is queued or running here.
    pub fn get(&self, id: &str) -> Option<Arc<LiveFlight>> {
        self.map().get(id).cloned()
    }

    /// Number of live flights.
    pub fn len(&self) -> usize {
        self.map().len()
    }

    /// True when no flight is live.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> Arc<Plan> {
        let doc: crate::flight::FlightDocument =
            crate::flight::from_json(r#"{"waypoints": [[0,0,0],[1,0,1]]}"#).expect("document");
        let spec = doc.to_spec(&crate::flight::Caps::default()).expect("spec");
        Arc::new(crate::flight::plan_flight(&spec).expect("plan"))
    }

    #[test]
    fn attach_sees_backlog_then_stream_without_gap() {
        let live = LiveFlight::new(plan(), None);
        let f = |t: f64| Frame {
            t,
            ..Frame::default()
        };
        live.push(&f(0.0));
        live.push(&f(0.01));
        let mut a = live.attach();
        assert_eq!(a.backlog, 2);
        live.push(&f(0.02));
        assert_eq!(
            live.frames_between(0, a.backlog).len(),
            2,
            "the backlog stays put"
        );
        assert_eq!(live.frames_between(1, 99)[1].t, 0.02);
        assert!(live.frames_between(5, 9).is_empty());
        match a.rx.try_recv() {
            Ok(LiveEvent::Frame(lf)) => {
                assert_eq!(lf.frame.t, 0.02);
                assert!(lf.json().contains("\"type\":\"frame\""));
            }
            other => panic!("expected a frame, got {other:?}"),
        }
    }
}

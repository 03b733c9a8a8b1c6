//! The localisation node's decisions, as an event handler without I/O. The process hands it the
//! map (`on_map`), each odometry reading (`on_odom`, answered with the state in `map`), each scan
//! (`on_scan`, answered with the estimate) and initial poses (`on_initial_pose`). What it owns:
//! every message's frame checked (odometry in `odom`, scans in `base_link`, initial poses in
//! `map`; refused otherwise, naming both); each scan used at the odometry stamped nearest to it
//! (within 20 ms); the filter updated only after `update_min_d` or `update_min_a` of motion (a
//! standing robot's filter does not collapse on repeated scans); global localisation over the
//! free space when no initial pose was given; the state published only while localised; a sample
//! of the weighed particles at most every 0.2 s (every second while standing), for the viewers.

use std::collections::VecDeque;

use merlin_interfaces::{
    Frame, Header, Level, LocalisationStatus, Particle, ParticleCloud, ParticlesHeader, Pose2, PoseEstimate, Report, ScanHeader,
    VehicleState,
};
use merlin_world::OccupancyGrid;

use crate::field::Surfaces;
use crate::filter::Beam;
use crate::pose::{Se2, wrap};
use crate::search;
use crate::{Estimate, LikelihoodField, LocalisationConfig, OdomDelta, ParticleFilter};

/// Odometry readings kept to match scans against (1 s at 100 Hz).
const HISTORY: usize = 100;
/// A scan is used only at an odometry reading stamped within this of it [ns].
const MAX_SKEW_NS: u64 = 20_000_000;
/// Localised below this spread of position [m] and heading [rad]...
const LOCALISED: (f64, f64) = (0.2, 0.2);
/// ... and lost above this one.
const LOST: (f64, f64) = (0.5, 0.5);
/// ... or when the scans fit less than this share as well as they did where the filter was right.
const LOST_FIT: f64 = 0.3;
/// The particles are published at most this often [ns] of scan time...
const PARTICLES_PERIOD_NS: u64 = 200_000_000;
/// ... and, while a standing robot's filter is not updated, this often (a viewer that joined
/// since gets them: a best-effort topic keeps nothing for it).
const PARTICLES_IDLE_NS: u64 = 1_000_000_000;
/// ... at most this many of them (every k-th when there are more).
pub const PARTICLES_SHOWN: usize = 500;
/// Odometry that moves more than this between two readings [m, rad] jumped (a reset).
const ODOM_JUMP: (f64, f64) = (0.5, 0.5);
/// Updates in a row that must be tight before a global localisation counts as localised.
const TIGHT_UPDATES: usize = 10;
/// While not localised, the global search runs at most this often [ns] of scan time (its
/// hypotheses move with the odometry in between).
const SEARCH_PERIOD_NS: u64 = 1_000_000_000;
/// A hypothesis of the search gets recovery particles only when it fits the scan better than the
/// estimate does by this much: mean ln p per beam on the wide field (a perfect beam scores about
/// −0.05, one 0.1 m off about −0.17).
const SEARCH_MARGIN: f64 = 0.05;
/// Two hypotheses of a search fit about alike when their scores are within this (mean ln p per
/// beam; with 180 beams weighed, under two nats a scan): a standing robot's repeated scans would
/// compound such an edge, true or not.
const AMBIGUOUS_WITHIN: f64 = 0.01;
/// ... but only for this many tight updates of a standing robot (5 s of scans at 10 Hz): a lost
/// robot stands, and one that never took the best fit would stand for good where two places look
/// alike; after them it takes the best, as a filter without the rule would at once.
const AMBIGUOUS_HOLD: usize = 50;
/// A standing, localised robot's filter is not updated, so a robot carried off while it stands
/// would go unnoticed: its scans are judged at the estimate instead. A beam fits when its end
/// lies within about two `sigma_hit` of an obstacle the map has (ln p within this of the best);
/// the robot was moved when fewer than [`STANDING_SHARE`] of the share that fitted as it stopped
/// fit for [`STANDING_MISFITS`] scans in a row (a person passing in front hides a few beams, a
/// carried robot's scan fits almost nowhere).
const FITS_WITHIN: f32 = 2.0;
const STANDING_SHARE: f64 = 0.5;
const STANDING_MISFITS: usize = 5;

/// What the process must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Publish the state in `map` on `state`.
    State(VehicleState),
    /// Publish the estimate on `pose`.
    Pose(PoseEstimate),
    /// Publish a sample of the particles on `particles`.
    Particles(ParticleCloud),
    /// Report a status.
    Status(Report<LocalisationStatus>),
}

/// The localisation node's state.
pub struct LocalisationNode {
    filter: ParticleFilter,
    /// The map's obstacle surfaces, computed once per map (both fields and a rebuild use them).
    surfaces: Option<Surfaces>,
    /// The likelihood fields: fine (tracking) and wide (localising globally, lost).
    fields: Option<[LikelihoodField; 2]>,
    /// Updates in a row whose estimate was tight enough to be localised.
    tight: usize,
    /// The range the fields were built for [m].
    field_range: f64,
    odom: VecDeque<(u64, Se2)>,
    /// The odometry pose of the last filter update.
    updated_at: Option<Se2>,
    map_to_odom: Option<Se2>,
    localised: bool,
    /// An initial pose waiting for the map: pose, sigma_xy, sigma_theta.
    pending: Option<(Se2, f64, f64)>,
    global: bool,
    /// The stamp of the scan whose particles were published last [ns].
    particles_at: Option<u64>,
    /// A global start waits for its first scan to seed the particles from the search.
    seed_pending: bool,
    /// The stamp of the scan the global search last ran on [ns].
    searched_at: Option<u64>,
    /// The last search found a second place fitting about as well as the best: tight updates
    /// count towards localised only while the robot moves (or after [`AMBIGUOUS_HOLD`]).
    ambiguous: bool,
    /// Tight updates of a standing robot not counted for that.
    held: usize,
    /// While a localised robot stands: the share of its scan's beams that fitted as it stopped,
    /// and the scans in a row since that fitted far worse (see [`STANDING_SHARE`]).
    standing: Option<(f64, usize)>,
    /// The last estimate.
    pub estimate: Option<Estimate>,
}

impl LocalisationNode {
    /// A node filtering with `cfg`; `global`: localise over the whole free space when no initial
    /// pose comes before the map.
    pub fn new(cfg: LocalisationConfig, global: bool) -> Self {
        Self {
            filter: ParticleFilter::new(cfg),
            surfaces: None,
            fields: None,
            tight: 0,
            field_range: 0.0,
            odom: VecDeque::with_capacity(HISTORY),
            updated_at: None,
            map_to_odom: None,
            localised: false,
            pending: None,
            global,
            particles_at: None,
            seed_pending: false,
            searched_at: None,
            ambiguous: false,
            held: 0,
            standing: None,
            estimate: None,
        }
    }

    /// The filter (particles, for drawing).
    pub fn filter(&self) -> &ParticleFilter {
        &self.filter
    }

    /// The map → odom correction, once there is one.
    pub fn map_to_odom(&self) -> Option<Se2> {
        self.map_to_odom
    }

    /// Whether the estimate is good enough to drive on.
    pub fn is_localised(&self) -> bool {
        self.localised
    }

    fn status(level: Level, code: LocalisationStatus, why: String) -> Action {
        Action::Status(Report::new(level, code, why))
    }

    fn wrong_frame(what: &str, got: Frame, want: Frame) -> Action {
        Action::Status(Report::always(
            Level::Warn,
            LocalisationStatus::WrongFrame,
            format!("{what} refused: frame {got:?}, must be {want:?}"),
        ))
    }

    /// A new map (validated by the process). The first one starts the filter: around a pending
    /// initial pose, or over the free space.
    pub fn on_map(&mut self, grid: OccupancyGrid) -> Vec<Action> {
        let range = if self.field_range > 0.0 { self.field_range } else { 8.0 };
        let surfaces = Surfaces::of(&grid, self.filter.config().free_clearance);
        let fields = fields_of(&surfaces, self.filter.config(), range);
        let mut out = Vec::new();
        if fields[0].free_cells() == 0 {
            out.push(Action::Status(Report::always(
                Level::Error,
                LocalisationStatus::MapRejected,
                "map refused: it has no free cell with room for the robot".to_string(),
            )));
            return out;
        }
        (self.surfaces, self.fields, self.field_range) = (Some(surfaces), Some(fields), range);
        if let Some((pose, sxy, sth)) = self.pending.take() {
            out.extend(self.start_at(pose, sxy, sth));
        } else if self.filter.is_empty() && self.global {
            out.extend(self.start_global());
        }
        out
    }

    fn start_global(&mut self) -> Vec<Action> {
        let Some([field, _]) = &self.fields else { return Vec::new() };
        self.filter.init_global(field);
        (self.updated_at, self.localised, self.map_to_odom, self.tight) = (None, false, None, 0);
        (self.seed_pending, self.searched_at, self.ambiguous) = (true, None, false);
        vec![Self::status(
            Level::Warn,
            LocalisationStatus::Localising,
            format!("global localisation: {} particles over {} free cells", self.filter.len(), field.free_cells()),
        )]
    }

    /// The global search on this scan's `beams` where it is due: a global start's first scan
    /// seeds the particles from it ([`Self::seed`]); a filter that is not localised gets fresh
    /// hypotheses for its recovery particles once every [`SEARCH_PERIOD_NS`] ([`Self::refresh`]).
    /// A localised filter keeps none.
    fn search(&mut self, info: &ScanHeader, beams: &[Beam]) -> Option<Action> {
        if self.localised {
            self.filter.set_hypotheses(&[]);
            return None;
        }
        let stamp = info.header.stamp_ns;
        if self.searched_at.is_some_and(|t| stamp >= t && stamp - t < SEARCH_PERIOD_NS) {
            return None;
        }
        let hypotheses = search::search(&self.fields.as_ref()?[1], beams, self.filter.config());
        let best = hypotheses.first()?;
        self.searched_at = Some(stamp);
        // two places that fit about alike: standing still cannot tell them apart
        self.ambiguous = hypotheses.get(1).is_some_and(|h| best.score - h.score < AMBIGUOUS_WITHIN);
        if std::mem::take(&mut self.seed_pending) {
            return self.seed(&hypotheses);
        }
        self.refresh(stamp, beams, hypotheses);
        None
    }

    /// A global start's particles around the search's `hypotheses`.
    fn seed(&mut self, hypotheses: &[search::Hypothesis]) -> Option<Action> {
        let [_, wide] = self.fields.as_ref()?;
        self.filter.init_hypotheses(hypotheses, wide);
        let best = hypotheses.first()?.pose;
        Some(Self::status(
            Level::Warn,
            LocalisationStatus::Localising,
            format!(
                "global search: {} hypotheses, the best at {:.2}, {:.2}, {:.2}{}; {} particles",
                hypotheses.len(),
                best.x,
                best.y,
                best.theta,
                if self.ambiguous { " (another fits about as well: found only once it moves)" } else { "" },
                self.filter.len()
            ),
        ))
    }

    /// The recovery's hypotheses from a search at `stamp`: only poses that fit clearly better than
    /// where the filter believes the robot is (its estimate carried by the odometry, climbed to its
    /// best fit) get particles, so a place that fits poorly anyway (long beams, few features)
    /// does not pull the filter into a look-alike room.
    fn refresh(&mut self, stamp: u64, beams: &[Beam], hypotheses: Vec<search::Hypothesis>) {
        let Some([_, wide]) = &self.fields else { return };
        let at = self.odom_at(stamp).and_then(|now| self.carried(now));
        let bar =
            at.and_then(|p| search::score_near(wide, beams, self.filter.config(), &p)).map_or(f64::NEG_INFINITY, |s| s + SEARCH_MARGIN);
        let better: Vec<_> = hypotheses.into_iter().filter(|h| h.score > bar).collect();
        self.filter.set_hypotheses(&better);
    }

    fn start_at(&mut self, pose: Se2, sxy: f64, sth: f64) -> Vec<Action> {
        self.filter.init_pose(pose, sxy, sth);
        (self.seed_pending, self.searched_at, self.ambiguous) = (false, None, false);
        self.filter.set_hypotheses(&[]);
        self.updated_at = None;
        // drive on it at once, as the operator said (the next scan corrects it)
        if let Some(&(_, odom)) = self.odom.back() {
            self.map_to_odom = Some(pose.compose(&odom.inverse()));
        }
        self.localised = true;
        vec![Action::Status(Report::always(
            Level::Ok,
            LocalisationStatus::InitialPose,
            format!("initial pose {:.2}, {:.2}, {:.2} (sigma {sxy:.2} m, {sth:.2} rad)", pose.x, pose.y, pose.theta),
        ))]
    }

    /// An initial pose (validated by the process): the particles start again around it, with its
    /// covariance or, where it gives none, the configured spread.
    pub fn on_initial_pose(&mut self, p: &PoseEstimate) -> Vec<Action> {
        if p.header.frame != Frame::Map {
            return vec![Self::wrong_frame("initial pose", p.header.frame, Frame::Map)];
        }
        let cfg = self.filter.config();
        let sxy =
            if p.covariance[0] + p.covariance[4] > 0.0 { ((p.covariance[0] + p.covariance[4]) / 2.0).sqrt() } else { cfg.initial_sigma_xy };
        let sth = if p.covariance[8] > 0.0 { p.covariance[8].sqrt() } else { cfg.initial_sigma_theta };
        let pose = Se2::from(p.pose);
        if self.fields.is_none() {
            self.pending = Some((pose, sxy, sth));
            return vec![Self::status(Level::Warn, LocalisationStatus::WaitingForMap, "initial pose kept until the map arrives".into())];
        }
        self.start_at(pose, sxy, sth)
    }

    /// An odometry reading (validated by the process): the state in `map` while localised. A
    /// jump of the odometry (a restarted motor controller or bridge counts from its start again)
    /// re-anchors the correction on the estimate instead of moving the particles by it.
    pub fn on_odom(&mut self, s: &VehicleState) -> Vec<Action> {
        if s.header.frame != Frame::Odom {
            return vec![Action::Status(refusal("odometry", s.header.frame, Frame::Odom))];
        }
        let pose = Se2::from(s.pose);
        let mut out = Vec::new();
        if let Some(&(_, last)) = self.odom.back() {
            let (d, a) = OdomDelta::between(last, pose).size();
            if d > ODOM_JUMP.0 || a > ODOM_JUMP.1 {
                out.push(self.reanchor(last, pose, d, a));
            }
        }
        if self.odom.len() == HISTORY {
            self.odom.pop_front();
        }
        self.odom.push_back((s.header.stamp_ns, pose));
        if let Some(m2o) = self.map_to_odom.filter(|_| self.localised) {
            let header = Header { frame: Frame::Map, ..s.header };
            out.push(Action::State(VehicleState { header, pose: Pose2::from(m2o.compose(&pose)), ..*s }));
        }
        out
    }

    /// The odometry jumped from `last` to `now`: the motion since the last update (up to `last`)
    /// is applied to the particles, the correction re-anchored so that the robot stays where it
    /// was, and the odometry history starts again.
    fn reanchor(&mut self, last: Se2, now: Se2, d: f64, a: f64) -> Action {
        if let Some(at) = self.updated_at {
            self.filter.predict(&OdomDelta::between(at, last));
            self.updated_at = Some(now);
        }
        if let Some(m2o) = self.map_to_odom {
            self.map_to_odom = Some(m2o.compose(&last).compose(&now.inverse()));
        }
        self.odom.clear();
        Action::Status(Report::always(
            Level::Warn,
            LocalisationStatus::OdometryReset,
            format!(
                "the odometry jumped by {d:.2} m and {a:.2} rad between two readings (a restarted controller?): re-anchored on the estimate"
            ),
        ))
    }

    /// The last estimate carried by the odometry from its update to the reading `now`.
    fn carried(&self, now: Se2) -> Option<Se2> {
        self.estimate.zip(self.updated_at).map(|(e, then)| e.pose.compose(&then.between(&now)))
    }

    /// A standing, localised robot's scan judged at the estimate: the Lost status when it was
    /// carried off (see [`STANDING_SHARE`]), the filter then no longer localised.
    fn carried_off(&mut self, odom: Se2, info: &ScanHeader, ranges: &[f32]) -> Option<Action> {
        let (Some(at), Some([fine, _])) = (self.carried(odom), &self.fields) else { return None };
        let beams = beams_of(info, ranges, self.filter.config().beams);
        if beams.is_empty() {
            return None;
        }
        let bar = fine.best_log_likelihood() - FITS_WITHIN;
        let fitting = beams
            .iter()
            .filter(|b| {
                let (x, y) = at.apply(b.range * b.angle.cos(), b.range * b.angle.sin());
                fine.log_likelihood(x, y) >= bar
            })
            .count();
        let share = fitting as f64 / beams.len() as f64;
        let (stopped, misfits) = self.standing.unwrap_or((share, 0));
        let misfits = if share < STANDING_SHARE * stopped { misfits + 1 } else { 0 };
        self.standing = Some((stopped, misfits));
        if misfits < STANDING_MISFITS {
            return None;
        }
        (self.localised, self.tight, self.standing) = (false, 0, None);
        Some(Self::status(
            Level::Error,
            LocalisationStatus::Lost,
            format!(
                "lost: standing, but {:.0} % of the scan's beams fit the map at the estimate, {:.0} % as it stopped, {misfits} scans in a row: moved by something other than its wheels",
                share * 100.0,
                stopped * 100.0
            ),
        ))
    }

    fn odom_at(&self, stamp: u64) -> Option<Se2> {
        self.odom.iter().min_by_key(|(t, _)| t.abs_diff(stamp)).filter(|(t, _)| t.abs_diff(stamp) <= MAX_SKEW_NS).map(|&(_, p)| p)
    }

    /// A scan (validated by the process): the filter moved by the odometry since its last update,
    /// weighed, resampled; the estimate published.
    pub fn on_scan(&mut self, info: &ScanHeader, ranges: &[f32]) -> Vec<Action> {
        if info.header.frame != Frame::BaseLink {
            return vec![Self::wrong_frame("scan", info.header.frame, Frame::BaseLink)];
        }
        let mut out = Vec::new();
        if self.fields.is_none() {
            out.push(Self::status(Level::Warn, LocalisationStatus::WaitingForMap, "scans arrive, no map yet".into()));
            return out;
        }
        if (info.range_max as f64 - self.field_range).abs() > 1e-3 && info.range_max > 0.0 {
            // the beam model's uniform part depends on the sensor's reach: rebuild once
            self.field_range = info.range_max as f64;
            if let Some(g) = &self.surfaces {
                self.fields = Some(fields_of(g, self.filter.config(), self.field_range));
            }
        }
        if self.filter.is_empty() && !self.global {
            out.push(Self::status(Level::Warn, LocalisationStatus::Localising, "waiting for an initial pose (merlin initial-pose)".into()));
            return out;
        }
        let Some(odom) = self.odom_at(info.header.stamp_ns) else {
            out.push(Self::status(Level::Warn, LocalisationStatus::NoOdometry, "a scan without odometry within 20 ms: not used".into()));
            return out;
        };
        let mut moved = false;
        if let Some(last) = self.updated_at {
            let delta = OdomDelta::between(last, odom);
            let (d, a) = delta.size();
            let cfg = self.filter.config();
            moved = d >= cfg.update_min_d || a >= cfg.update_min_a;
            // while localised, a standing robot's repeated scans would only collapse the
            // particles; while not, every scan helps find the robot
            if self.localised && d < cfg.update_min_d && a < cfg.update_min_a {
                match self.carried_off(odom, info, ranges) {
                    None => {
                        // the same particles again now and then, for a viewer that joined since
                        out.extend(particles_due(&mut self.particles_at, &self.filter, info, PARTICLES_IDLE_NS));
                        return out;
                    }
                    // lost: this scan updates the filter as a lost one's, and the search runs
                    Some(lost) => out.push(lost),
                }
            } else {
                self.standing = None;
            }
            self.filter.predict(&delta);
        }
        let beams = beams_of(info, ranges, self.filter.config().beams);
        out.extend(self.search(info, &beams));
        let [fine, wide] = self.fields.as_ref().expect("checked above");
        let field = if self.localised { fine } else { wide };
        let corrected = self.filter.correct(field, fine, &beams).is_some();
        // the estimate from the weighed particles, before resampling evens the weights out
        let estimate = self.filter.estimate();
        out.extend(particles_due(&mut self.particles_at, &self.filter, info, PARTICLES_PERIOD_NS));
        if corrected && self.filter.resample_due() {
            self.filter.resample(field);
        }
        // where the last estimate would be now by the odometry: a localised filter whose best
        // cluster lands far from it has switched to another hypothesis, which is a lost robot's
        // estimate, not a state to drive on
        let expected = self.carried(odom);
        self.updated_at = Some(odom);
        let Some(est) = estimate else { return out };
        self.estimate = Some(est);
        let jump = expected.map_or((0.0, 0.0), |x| ((est.pose.x - x.x).hypot(est.pose.y - x.y), wrap(est.pose.theta - x.theta).abs()));
        let m2o = est.pose.compose(&odom.inverse());
        self.map_to_odom = Some(m2o);
        let (sxy, sth) = (est.sigma_xy(), est.sigma_theta());
        let fit = self.filter.fit();
        let tight = sxy < LOCALISED.0 && sth < LOCALISED.1 && est.share > 0.7 && fit > 0.7;
        // where two places fit alike, a standing robot's repeated scans only compound a small
        // edge of one of them: those updates neither count nor break the run
        self.held = if tight && !moved && self.ambiguous { self.held + 1 } else { 0 };
        self.tight = match (tight, moved || !self.ambiguous || self.held > AMBIGUOUS_HOLD) {
            (true, true) => self.tight + 1,
            (true, false) => self.tight,
            (false, _) => 0,
        };
        if !self.localised && self.tight >= TIGHT_UPDATES {
            self.localised = true;
            out.push(Self::status(
                Level::Ok,
                LocalisationStatus::Localised,
                format!("localised at {:.2}, {:.2}, {:.2} (sigma {sxy:.3} m, {sth:.3} rad)", est.pose.x, est.pose.y, est.pose.theta),
            ));
        } else if self.localised
            && (sxy > LOST.0 || sth > LOST.1 || est.share < 0.3 || fit < LOST_FIT || jump.0 > LOST.0 || jump.1 > LOST.1)
        {
            (self.localised, self.tight) = (false, 0);
            out.push(Self::status(
                Level::Error,
                LocalisationStatus::Lost,
                format!(
                    "lost: sigma {sxy:.2} m, {sth:.2} rad, {:.0} % of the weight in the best cluster, scans fit {:.0} % as well as usual, the estimate moved {:.2} m, {:.2} rad more than the odometry",
                    est.share * 100.0,
                    fit * 100.0,
                    jump.0,
                    jump.1
                ),
            ));
        }
        out.push(Action::Pose(PoseEstimate {
            header: Header { frame: Frame::Map, ..info.header },
            pose: est.pose.into(),
            covariance: est.covariance,
            map_to_odom: m2o.into(),
            particles: self.filter.len() as u32,
        }));
        out
    }
}

/// `filter`'s particles at the scan `info`, when `period` [ns] has passed since those of
/// `last` (or the stamps went back: a replay looped).
fn particles_due(last: &mut Option<u64>, filter: &ParticleFilter, info: &ScanHeader, period: u64) -> Option<Action> {
    let stamp = info.header.stamp_ns;
    if last.is_some_and(|at| stamp >= at && stamp - at < period) {
        return None;
    }
    *last = Some(stamp);
    Some(Action::Particles(particle_sample(filter, Header { frame: Frame::Map, ..info.header })))
}

/// At most [`PARTICLES_SHOWN`] of `filter`'s particles, evenly through them, their weights
/// summing to 1.
fn particle_sample(filter: &ParticleFilter, header: Header) -> ParticleCloud {
    let total = filter.len();
    let every = total.div_ceil(PARTICLES_SHOWN).max(1);
    let mut particles: Vec<Particle> = filter
        .particles()
        .step_by(every)
        .map(|(p, w)| Particle { x: p.x as f32, y: p.y as f32, theta: p.theta as f32, weight: w as f32 })
        .collect();
    let sum: f32 = particles.iter().map(|p| p.weight).sum();
    if sum > 0.0 && sum.is_finite() {
        particles.iter_mut().for_each(|p| p.weight /= sum);
    }
    ParticleCloud { info: ParticlesHeader { header, total: total as u32 }, particles }
}

/// The refusal of a message in the wrong frame, naming both.
fn refusal(what: &str, got: Frame, want: Frame) -> Report<LocalisationStatus> {
    Report::always(Level::Warn, LocalisationStatus::WrongFrame, format!("{what} refused: frame {got:?}, must be {want:?}"))
}

/// The fine and the wide likelihood fields of a map's `surfaces`.
fn fields_of(surfaces: &Surfaces, cfg: &LocalisationConfig, range: f64) -> [LikelihoodField; 2] {
    [LikelihoodField::of(surfaces, cfg, cfg.sigma_hit, range), LikelihoodField::of(surfaces, cfg, cfg.sigma_hit_global, range)]
}

/// At most `n` beams of a scan, evenly spread over it, those without a return (infinite, beyond
/// the reach or closer than the minimum) left out: the likelihood field has nothing to say of them.
pub fn beams_of(info: &ScanHeader, ranges: &[f32], n: usize) -> Vec<Beam> {
    let stride = (ranges.len() as f64 / n.max(1) as f64).max(1.0);
    let (lo, hi) = (info.range_min.max(0.0), info.range_max);
    (0..n.min(ranges.len()))
        .map(|k| (k as f64 * stride) as usize)
        .filter_map(|i| {
            let r = ranges[i];
            (r.is_finite() && r >= lo && r < hi)
                .then_some(Beam { angle: (info.angle_min + info.angle_increment * i as f32) as f64, range: r as f64 })
        })
        .collect()
}

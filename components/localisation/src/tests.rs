//! The filter on a drive through a synthetic room and on the office scene's floor plan, against an
//! independent ray caster: it tracks a drifting odometry, finds itself from nowhere (by the global
//! search where random particles do not), recovers from a kidnap, and publishes no state while lost.

use merlin_interfaces::{Frame, Header, Pose2, ScanHeader, VehicleState};
use merlin_world::{Cell, OccupancyGrid};

use crate::pose::{Se2, wrap};
use crate::{Action, LocalisationConfig, LocalisationNode};

/// An 8 × 6 m room at 5 cm with a few boxes, none symmetric to another.
fn room() -> OccupancyGrid {
    let (w, h, res) = (160, 120, 0.05);
    let boxes = [(1.0, 1.0, 1.6, 1.4), (5.0, 3.5, 5.3, 5.2), (3.0, 4.5, 3.8, 4.7), (6.5, 0.8, 7.2, 1.1)];
    let cells = (0..w * h)
        .map(|i| {
            let (c, r) = (i % w, i / w);
            let (x, y) = ((c as f64 + 0.5) * res, (r as f64 + 0.5) * res);
            let wall = c == 0 || r == 0 || c == w - 1 || r == h - 1;
            if wall || boxes.iter().any(|&(x0, y0, x1, y1)| x >= x0 && x <= x1 && y >= y0 && y <= y1) { Cell::Occupied } else { Cell::Free }
        })
        .collect();
    OccupancyGrid::new(w, h, res, [0.0, 0.0], cells).unwrap()
}

/// 181 beams over 180°, marched in quarter cells to the first occupied cell, up to 6 m.
fn scan(g: &OccupancyGrid, p: Se2) -> (ScanHeader, Vec<f32>) {
    let n = 181;
    let info = ScanHeader {
        header: Header { frame: Frame::BaseLink, ..Default::default() },
        angle_min: -std::f32::consts::FRAC_PI_2,
        angle_increment: std::f32::consts::PI / (n - 1) as f32,
        range_min: 0.02,
        range_max: 6.0,
    };
    let ranges = (0..n)
        .map(|i| {
            let a = p.theta + (info.angle_min + info.angle_increment * i as f32) as f64;
            let mut r = 0.0;
            while r < 6.0 {
                let hit = g.cell_of(p.x + r * a.cos(), p.y + r * a.sin()).is_none_or(|(c, row)| g.get(c, row) == Cell::Occupied);
                if hit {
                    return r as f32;
                }
                r += g.resolution / 4.0;
            }
            f32::INFINITY
        })
        .collect();
    (info, ranges)
}

/// Drives the truth round a circle of 1.3 m about (3.4, 2.9) for `seconds` at 0.5 m/s, with
/// odometry that overestimates distance by 5 % and turns 0.1 rad/m too little; a kidnap turns the
/// truth a quarter round the circle's centre (1.8 m and 90°); calls `each` with the node after
/// every scan.
fn drive(
    node: &mut LocalisationNode,
    seconds: f64,
    kidnap_at: Option<f64>,
    odom_reset_at: Option<f64>,
    mut each: impl FnMut(f64, Se2, &LocalisationNode),
) {
    let g = room();
    let (mut truth, mut odom) = (Se2::new(3.4, 1.6, 0.0), Se2::new(0.0, 0.0, 0.0));
    let centre = Se2::new(3.4, 2.9, 0.0);
    let dt = 0.01;
    let mut kidnap = kidnap_at;
    let mut reset = odom_reset_at;
    for step in 0..(seconds / dt) as u64 {
        let t = step as f64 * dt;
        let (v, w) = (0.5, 0.5 / 1.3);
        truth = truth.compose(&Se2::new(v * dt, 0.0, w * dt));
        odom = odom.compose(&Se2::new(1.05 * v * dt, 0.0, (w - 0.1 * v) * dt));
        if reset.is_some_and(|r| t >= r) {
            // a restarted controller counts from zero again
            reset = None;
            odom = Se2::new(0.0, 0.0, 0.0);
        }
        if kidnap.is_some_and(|k| t >= k) {
            kidnap = None;
            let quarter = Se2::new(centre.x, centre.y, std::f64::consts::FRAC_PI_2);
            truth = quarter.compose(&centre.inverse()).compose(&truth);
        }
        let stamp = step * 10_000_000;
        let header = Header { stamp_ns: stamp, seq: step, frame: Frame::Odom };
        node.on_odom(&VehicleState { header, pose: Pose2::from(odom), v, phi: 0.0 });
        if step % 10 == 0 {
            let (mut info, ranges) = scan(&g, truth);
            info.header.stamp_ns = stamp;
            node.on_scan(&info, &ranges);
            each(t, truth, node);
        }
    }
}

fn error(node: &LocalisationNode, truth: Se2) -> (f64, f64) {
    let e = node.estimate.expect("an estimate").pose;
    ((e.x - truth.x).hypot(e.y - truth.y), wrap(e.theta - truth.theta).abs())
}

#[test]
fn it_tracks_a_drifting_odometry_from_an_initial_pose() {
    let mut node = LocalisationNode::new(LocalisationConfig::default(), false);
    node.on_map(room());
    let init = merlin_interfaces::PoseEstimate { pose: Pose2 { x: 3.5, y: 1.7, theta: 0.1 }, ..Default::default() };
    assert!(matches!(node.on_initial_pose(&init)[..], [Action::Status(_)]));
    let (mut worst, mut sq, mut n) = (0.0f64, 0.0, 0);
    drive(&mut node, 30.0, None, None, |t, truth, node| {
        if t > 2.0 {
            let (e, h) = error(node, truth);
            worst = worst.max(e);
            sq += e * e;
            n += 1;
            assert!(h < 0.035, "heading {h} rad off at {t} s");
        }
    });
    let rms = (sq / n as f64).sqrt();
    assert!(rms < 0.05 && worst < 0.12, "rms {rms} m, worst {worst} m");
    assert!(node.is_localised());
}

#[test]
fn it_finds_itself_from_nowhere_and_after_a_kidnap() {
    let mut node = LocalisationNode::new(LocalisationConfig::default(), true);
    let started = node.on_map(room());
    assert!(format!("{started:?}").contains("global localisation"), "{started:?}");
    let mut found_at = None;
    let mut refound_at = None;
    drive(&mut node, 40.0, Some(20.0), None, |t, truth, node| {
        let (e, h) = error(node, truth);
        let good = e < 0.2 && h < 0.2 && node.is_localised();
        if t < 20.0 && good && found_at.is_none() {
            found_at = Some(t);
        }
        if t >= 20.0 && good && refound_at.is_none() {
            refound_at = Some(t - 20.0);
        }
        if !good && t >= 20.0 {
            refound_at = None; // must stay found
        }
    });
    let found = found_at.expect("never localised from nowhere");
    assert!(found < 10.0, "found after {found} s");
    let again = refound_at.expect("never recovered from the kidnap");
    assert!(again < 10.0, "recovered {again} s after the kidnap");
}

#[test]
fn messages_in_the_wrong_frame_are_refused_naming_both_frames() {
    let mut node = LocalisationNode::new(LocalisationConfig::default(), false);
    node.on_map(room());
    let odom_in_map = VehicleState { header: Header { frame: Frame::Map, ..Default::default() }, ..Default::default() };
    let r = format!("{:?}", node.on_odom(&odom_in_map));
    assert!(r.contains("WrongFrame") && r.contains("odometry refused: frame Map, must be Odom"), "{r}");
    let init = merlin_interfaces::PoseEstimate { header: Header { frame: Frame::Odom, ..Default::default() }, ..Default::default() };
    assert!(format!("{:?}", node.on_initial_pose(&init)).contains("initial pose refused: frame Odom, must be Map"));
    let (mut info, ranges) = scan(&room(), Se2::new(2.0, 2.0, 0.0));
    info.header.frame = Frame::Map;
    assert!(format!("{:?}", node.on_scan(&info, &ranges)).contains("scan refused: frame Map, must be BaseLink"));
    // in the right frame, odometry gives no state before an initial pose
    let ok = VehicleState { header: Header { frame: Frame::Odom, ..Default::default() }, ..Default::default() };
    assert_eq!(node.on_odom(&ok), vec![]);
}

#[test]
fn an_odometry_reset_re_anchors_the_correction_and_the_estimate_stays() {
    let mut node = LocalisationNode::new(LocalisationConfig::default(), false);
    node.on_map(room());
    node.on_initial_pose(&merlin_interfaces::PoseEstimate { pose: Pose2 { x: 3.4, y: 1.6, theta: 0.0 }, ..Default::default() });
    let mut worst_after = 0.0f64;
    drive(&mut node, 20.0, None, Some(10.0), |t, truth, node| {
        if t > 10.0 {
            worst_after = worst_after.max(error(node, truth).0);
        }
    });
    assert!(node.is_localised() && worst_after < 0.1, "after the odometry jumped back to zero: worst {worst_after} m");
}

#[test]
fn a_sample_of_the_particles_goes_out_at_most_every_fifth_of_a_second() {
    // localising globally (thousands of particles), driving 0.1 m per scan for 1 s: every scan
    // updates the filter; then standing 2 s, localised: no update, the particles once a second
    let mut node = LocalisationNode::new(LocalisationConfig::default(), true);
    node.on_map(room());
    let g = room();
    let mut clouds = Vec::new();
    for step in 0..60u64 {
        let stamp = step * 50_000_000;
        let driven = 0.1 * step.min(19) as f64;
        let truth = Se2::new(3.4 + driven, 1.6, 0.0);
        let header = Header { stamp_ns: stamp, seq: step, frame: Frame::Odom };
        let odom = Pose2 { x: driven, y: 0.0, theta: 0.0 };
        node.on_odom(&VehicleState { header, pose: odom, v: 2.0, phi: 0.0 });
        let (mut info, ranges) = scan(&g, truth);
        info.header.stamp_ns = stamp;
        clouds.extend(node.on_scan(&info, &ranges).into_iter().filter_map(|a| match a {
            Action::Particles(c) => Some(c),
            _ => None,
        }));
    }
    let stamps: Vec<u64> = clouds.iter().map(|c| c.info.header.stamp_ns / 1_000_000).collect();
    assert!(node.is_localised());
    assert_eq!(stamps, [0, 200, 400, 600, 800, 1800, 2800], "every fourth of 20 scans in 1 s, then every second [ms]");
    let shown = crate::node::PARTICLES_SHOWN;
    assert!(clouds[0].info.total as usize > shown, "thousands at the global start: {}", clouds[0].info.total);
    for c in &clouds {
        assert_eq!(c.info.header.frame, Frame::Map);
        let (n, total) = (c.particles.len(), c.info.total as usize);
        // every one of a few hundred; of thousands, every k-th, at most 500 and more than half
        assert!(if total <= shown { n == total } else { n <= shown && n * 2 > shown }, "{n} of {total}");
        let sum: f32 = c.particles.iter().map(|p| p.weight).sum();
        assert!((sum - 1.0).abs() < 1e-3, "weights sum to {sum}");
        c.validate().unwrap();
    }
}

/// The office scene's floor plan at 5 cm (three rooms either side of a corridor, desks, pillars).
fn office() -> OccupancyGrid {
    let file = merlin_maps::scene::parse(std::path::Path::new("office.json"), merlin_presets::OFFICE_SCENE.as_bytes()).unwrap();
    merlin_world::World::from_scene(&file.scene(), None).unwrap().to_grid(0.05).unwrap()
}

/// Seconds until a robot standing at `truth` on `map` is localised there (within 0.2 m and
/// 0.2 rad) from nowhere, scanning at 10 Hz; None if not within `seconds`.
fn found_standing(cfg: LocalisationConfig, map: &OccupancyGrid, truth: Se2, seconds: f64) -> Option<f64> {
    let mut node = LocalisationNode::new(cfg, true);
    node.on_map(map.clone());
    for k in 0..(seconds * 10.0) as u64 {
        let header = Header { stamp_ns: k * 100_000_000, seq: k, frame: Frame::Odom };
        node.on_odom(&VehicleState { header, pose: Pose2::default(), v: 0.0, phi: 0.0 });
        let (mut info, ranges) = scan(map, truth);
        info.header.stamp_ns = header.stamp_ns;
        node.on_scan(&info, &ranges);
        if node.is_localised() && error(&node, truth).0 < 0.2 && error(&node, truth).1 < 0.2 {
            return Some(k as f64 / 10.0);
        }
    }
    None
}

#[test]
fn on_the_office_a_standing_robot_finds_itself_by_the_global_search_where_random_particles_do_not() {
    let map = office();
    // in three rooms: the start's, the goal's, one beside the start's
    let rooms = [Se2::new(1.5, 2.2, 0.0), Se2::new(11.2, 15.2, 0.0), Se2::new(12.0, 3.0, 2.0)];
    // in the room across the corridor from the goal's, facing its door, a place turned round in
    // the middle room fits within 0.01 per beam: standing still, the filter may not choose
    let alike = Se2::new(6.3, 13.1, -1.2);
    for seed in [1, 2] {
        for truth in rooms {
            let found = found_standing(LocalisationConfig { seed, ..Default::default() }, &map, truth, 3.0);
            assert!(found.is_some_and(|t| t <= 2.0), "seed {seed}, {truth:?}: found after {found:?} s");
        }
        let found = found_standing(LocalisationConfig { seed, ..Default::default() }, &map, alike, 3.0);
        assert_eq!(found, None, "seed {seed}: standing where another place fits about as well");
        // ... for 5 s: a lost robot stands, and must not stand there for good
        let found = found_standing(LocalisationConfig { seed, ..Default::default() }, &map, alike, 10.0);
        assert!(found.is_some_and(|t| t > 5.0), "seed {seed}: found after {found:?} s where two places fit alike");
        // the same with the particles spread at random over the free space, as AMCL does: a
        // standing robot's filter seldom holds a particle near enough to its pose
        let random = LocalisationConfig { seed, search_step: 0.0, ..Default::default() };
        let found = rooms.iter().filter(|&&t| found_standing(random, &map, t, 3.0).is_some()).count();
        assert!(found <= 1, "seed {seed}: random particles found {found} of {}", rooms.len());
    }
}

#[test]
fn kidnapped_to_another_room_the_state_goes_silent_until_found_there_and_never_lands_between() {
    let map = office();
    let (from, to) = (Se2::new(1.5, 2.2, 0.0), Se2::new(11.2, 15.2, std::f64::consts::PI));
    let mut node = LocalisationNode::new(LocalisationConfig::default(), false);
    node.on_map(map.clone());
    node.on_initial_pose(&merlin_interfaces::PoseEstimate { pose: Pose2::from(from), ..Default::default() });
    let (mut lost_at, mut states, mut found_at, mut truths) = (None, Vec::new(), None, Vec::new());
    for k in 0..80u64 {
        // creeping ahead at 0.2 m/s (a standing robot's filter is not updated); carried off to
        // the goal's room at 2 s, turned round, the odometry unaware
        let ahead = Se2::new(0.02 * k as f64, 0.0, 0.0);
        let truth = if k < 20 { from.compose(&ahead) } else { to.compose(&Se2::new(0.02 * (k - 20) as f64, 0.0, 0.0)) };
        let header = Header { stamp_ns: k * 100_000_000, seq: k, frame: Frame::Odom };
        for a in node.on_odom(&VehicleState { header, pose: Pose2::from(ahead), v: 0.2, phi: 0.0 }) {
            if let Action::State(s) = a {
                states.push((k, Se2::from(s.pose)));
            }
        }
        let (mut info, ranges) = scan(&map, truth);
        info.header.stamp_ns = header.stamp_ns;
        let said = format!("{:?}", node.on_scan(&info, &ranges));
        if k >= 20 && lost_at.is_none() && said.contains("Lost") {
            lost_at = Some(k);
        }
        if k >= 20 && found_at.is_none() && node.is_localised() && error(&node, truth).0 < 0.2 {
            found_at = Some(k);
        }
        truths.push(truth);
    }
    let lost = lost_at.expect("the kidnap was noticed");
    assert!(lost <= 30, "found lost {:.1} s after the kidnap", (lost - 20) as f64 / 10.0);
    let found = found_at.expect("found again in the goal's room");
    assert!(found <= 50, "found again {:.1} s after the kidnap", (found - 20) as f64 / 10.0);
    // silent from the loss until found again
    let between: Vec<_> = states.iter().filter(|(k, _)| *k > lost && *k < found).collect();
    assert!(between.is_empty(), "states while lost: {between:?}");
    // every state published is where the robot was before the kidnap (the odometry's view of it)
    // or where it truly is after it: none on the way from one hypothesis to the other
    let near = |p: &Se2, q: &Se2| (p.x - q.x).hypot(p.y - q.y) < 0.3 && wrap(p.theta - q.theta).abs() < 0.3;
    let before = |k: u64| from.compose(&Se2::new(0.02 * k as f64, 0.0, 0.0));
    for &(k, s) in &states {
        assert!(
            near(&s, &before(k)) || near(&s, &truths[k as usize]),
            "a state published at {:.1} s lies at neither place: {s:?}",
            k as f64 / 10.0
        );
    }
    assert!(states.last().is_some_and(|&(k, s)| near(&s, &truths[k as usize])), "driving on the true place at the end");
}

/// A robot standing localised at `from` on the office whose true pose is `truth(k)` at scan `k`
/// (10 Hz, the odometry still), its scans cast on `world(k)`: the scan at which it was found
/// lost and the first after that at which it was localised within 0.2 m of the truth.
fn standing(
    from: Se2,
    scans: u64,
    truth: impl Fn(u64) -> Se2,
    world: impl Fn(u64) -> OccupancyGrid,
) -> (Option<u64>, Option<u64>, Vec<String>) {
    let mut node = LocalisationNode::new(LocalisationConfig::default(), false);
    node.on_map(office());
    node.on_initial_pose(&merlin_interfaces::PoseEstimate { pose: Pose2::from(from), ..Default::default() });
    let (mut lost_at, mut found_at, mut said) = (None, None, Vec::new());
    for k in 0..scans {
        let header = Header { stamp_ns: k * 100_000_000, seq: k, frame: Frame::Odom };
        node.on_odom(&VehicleState { header, pose: Pose2::default(), v: 0.0, phi: 0.0 });
        let (mut info, ranges) = scan(&world(k), truth(k));
        info.header.stamp_ns = header.stamp_ns;
        let lost = node.on_scan(&info, &ranges).into_iter().find_map(|a| match a {
            Action::Status(r) if r.code == merlin_interfaces::LocalisationStatus::Lost => Some(r.reason.to_string()),
            _ => None,
        });
        if let Some(reason) = lost.filter(|_| lost_at.is_none()) {
            lost_at = Some(k);
            said.push(reason);
        } else if lost_at.is_some() && found_at.is_none() && node.is_localised() && error(&node, truth(k)).0 < 0.2 {
            found_at = Some(k);
        }
    }
    (lost_at, found_at, said)
}

#[test]
fn carried_off_while_it_stands_the_robot_finds_itself_lost_and_then_where_it_is() {
    let (from, to) = (Se2::new(1.5, 2.2, 0.0), Se2::new(11.2, 15.2, std::f64::consts::PI));
    // standing at the start for 3 s (localised there), carried to the goal's room, still standing
    let (lost, found, said) = standing(from, 120, |k| if k < 30 { from } else { to }, |_| office());
    let lost = lost.expect("the carrying was noticed");
    assert!((30..=40).contains(&lost), "found lost {:.1} s after being carried off", (lost as f64 - 30.0) / 10.0);
    assert!(said[0].contains("moved by something other than its wheels"), "{said:?}");
    let found = found.expect("found again in the goal's room");
    println!(
        "carried off while standing: found lost after {:.1} s, found again after {:.1} s",
        (lost as f64 - 30.0) / 10.0,
        (found as f64 - 30.0) / 10.0
    );
    assert!(found <= 100, "found again {:.1} s after being carried off", (found as f64 - 30.0) / 10.0);
}

#[test]
fn a_person_passing_in_front_of_a_standing_robot_does_not_lose_it() {
    let from = Se2::new(1.5, 2.2, 0.0);
    // a 0.5 m wide person crossing 0.8 m ahead from right to left at 1 m/s
    let with_person = |k: u64| {
        let map = office();
        let (px, py) = (from.x + 0.8, from.y - 2.0 + 0.1 * k as f64);
        let cells = (0..map.height)
            .flat_map(|r| (0..map.width).map(move |c| (c, r)))
            .map(|(c, r)| {
                let [x, y] = map.cell_center(c, r);
                if (x - px).hypot(y - py) <= 0.25 { Cell::Occupied } else { map.get(c, r) }
            })
            .collect();
        OccupancyGrid::new(map.width, map.height, map.resolution, map.origin, cells).unwrap()
    };
    let (lost, _, said) = standing(from, 60, |_| from, with_person);
    assert!(lost.is_none(), "lost at scan {lost:?}: {said:?}");
}

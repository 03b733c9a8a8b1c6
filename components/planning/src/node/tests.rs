//! The planning node's decisions, driven event by event with real searches on small maps.

use super::*;
use merlin_interfaces::{ClearRequest, Frame, GridHeader, Header, Pose2, ReplanReason};
use merlin_planner::Robot;

fn settings() -> Settings {
    let mut robot: Robot = merlin_presets::robot(None).unwrap();
    // the robot's own margin and the process's default extra margin
    robot.safety_margin += crate::EXTRA_MARGIN;
    let mut planner = merlin_presets::planner("default", None).unwrap();
    planner.time_limit = 2.0;
    let recovery = merlin_presets::node_table(None, "recovery", merlin_presets::RECOVERY).unwrap();
    let extra_margin = crate::EXTRA_MARGIN;
    Settings { robot, planner, seed: 10, unknown_free: false, relief_length: 1.0, goal_margin: 0.5, extra_margin, recovery }
}

fn header(stamp_ns: u64) -> Header {
    Header { stamp_ns, seq: 0, frame: Frame::Map }
}

/// A free 10 × 6 m map at 0.1 m with a wall at x = 5 from y = `wall_from` up (none when >= 6).
fn map(stamp_ns: u64, wall_from: f64) -> Grid {
    grid(stamp_ns, |row, col| col == 50 && row as f64 * 0.1 >= wall_from)
}

/// A 10 × 6 m map at 0.1 m, the cells (row, column) where `occupied` holds occupied.
fn grid(stamp_ns: u64, occupied: impl Fn(u32, u32) -> bool) -> Grid {
    grid_at(stamp_ns, 0.1, occupied)
}

/// A 10 × 6 m map with cells of `res` [m], the cells (row, column) where `occupied` holds occupied.
fn grid_at(stamp_ns: u64, res: f64, occupied: impl Fn(u32, u32) -> bool) -> Grid {
    let (w, h) = ((10.0 / res).round() as u32, (6.0 / res).round() as u32);
    let cells = (0..h).flat_map(|r| (0..w).map(move |c| (r, c))).map(|(r, c)| if occupied(r, c) { 100 } else { 0 }).collect();
    Grid { info: GridHeader { header: header(stamp_ns), width: w, height: h, resolution: res, origin: Pose2::default() }, cells }
}

fn state(stamp_ns: u64, x: f64, y: f64, v: f64) -> VehicleState {
    VehicleState { header: header(stamp_ns), pose: Pose2 { x, y, theta: 0.0 }, v, phi: 0.0 }
}

fn goal(stamp_ns: u64, x: f64, y: f64) -> Goal {
    Goal { header: header(stamp_ns), pose: Pose2 { x, y, theta: 0.0 }, pos_tol: 0.5, yaw_tol: 0.785, heading_free: false }
}

fn codes(actions: &[Action]) -> Vec<PlanningStatus> {
    actions.iter().filter_map(|a| if let Action::Status(r) = a { Some(r.code) } else { None }).collect()
}

fn search(actions: Vec<Action>) -> Option<Search> {
    actions.into_iter().find_map(|a| if let Action::Search(s) = a { Some(*s) } else { None })
}

fn published(actions: &[Action]) -> Option<&Trajectory> {
    actions.iter().find_map(|a| if let Action::Publish(t) = a { Some(t) } else { None })
}

fn run(s: &Search) -> PlanOutcome {
    s.planner.plan(&s.problem, s.seed)
}

/// A node with a map and a state at (1, 3), standing.
fn ready() -> PlanningNode {
    let mut n = PlanningNode::new(settings());
    assert!(n.on_map(&map(100, 9.0)).is_empty());
    n.on_state(state(200, 1.0, 3.0, 0.0));
    n
}

#[test]
fn a_goal_is_planned_from_the_first_state_after_it_and_published() {
    let mut n = PlanningNode::new(settings());
    n.on_goal(goal(150, 8.0, 3.0));
    assert_eq!(codes(&n.on_tick()), [PlanningStatus::Waiting], "no map yet");
    n.on_map(&map(100, 9.0));
    n.on_state(state(120, 0.5, 3.0, 0.0));
    assert!(n.on_tick().is_empty(), "the only state is older than the goal");
    n.on_state(state(200, 1.0, 3.0, 0.0));
    let s = search(n.on_tick()).expect("a search");
    assert_eq!((s.problem.start.x, s.seed, s.plan_id), (1.0, 10, 1), "start from the state after the goal, the first seed");
    assert_eq!(s.problem.goal.pos_tol, 0.25, "plans end within half the goal's tolerance");
    assert!(n.searching() && n.on_tick().is_empty(), "one search at a time");
    let out = n.on_search_done(run(&s), 0.1);
    let t = published(&out).expect("a trajectory");
    assert!(!t.info.hold && t.points.len() > 10 && t.info.plan_id == 1);
    assert_eq!(codes(&out), [PlanningStatus::Published]);
}

#[test]
fn a_new_goal_supersedes_the_running_search() {
    let mut n = ready();
    n.on_goal(goal(300, 8.0, 3.0));
    n.on_state(state(310, 1.0, 3.0, 0.0));
    let first = search(n.on_tick()).unwrap();
    assert_eq!(codes(&n.on_goal(goal(400, 8.0, 1.0))), [PlanningStatus::GoalAccepted]);
    n.on_state(state(410, 1.0, 3.0, 0.0));
    let out = n.on_search_done(run(&first), 0.1);
    assert_eq!(codes(&out), [PlanningStatus::Superseded]);
    assert!(published(&out).is_none(), "the old goal's trajectory is dropped");
    let second = search(n.on_tick()).unwrap();
    assert_eq!((second.problem.goal.y, second.seed), (1.0, 11), "the next seed: one plan before it");
}

#[test]
fn a_map_change_under_the_trajectory_holds_then_replans_from_standing() {
    let mut n = ready();
    n.on_goal(goal(300, 8.0, 3.0));
    n.on_state(state(310, 1.0, 3.0, 0.0));
    let s = search(n.on_tick()).unwrap();
    n.on_search_done(run(&s), 0.1);
    // a wall across the whole height: the trajectory collides
    let out = n.on_map(&map(500, 0.0));
    assert_eq!(codes(&out), [PlanningStatus::ReplanMapChanged]);
    let hold = published(&out).expect("a hold first");
    assert!(hold.info.hold && hold.points.is_empty() && hold.info.plan_id == 2);
    n.on_state(state(510, 2.0, 3.0, 0.3));
    assert!(search(n.on_tick()).is_none(), "a replan waits for the robot to stand");
    n.on_state(state(520, 2.1, 3.0, 0.0));
    let again = search(n.on_tick()).expect("replanned");
    assert_eq!(again.problem.start.x, 2.1);
    // a map that does not touch the trajectory changes nothing
    let mut m = ready();
    m.on_goal(goal(300, 4.0, 3.0));
    m.on_state(state(310, 1.0, 3.0, 0.0));
    let s = search(m.on_tick()).unwrap();
    m.on_search_done(run(&s), 0.1);
    assert!(m.on_map(&map(600, 5.5)).is_empty(), "the wall beyond the goal: no replan");
}

#[test]
fn the_trackers_request_replans_from_where_the_robot_stands() {
    let mut n = ready();
    let r = ReplanRequest { header: header(300), plan_id: 1, reason: ReplanReason::NoManoeuvre, attempt: 1, ..Default::default() };
    assert!(n.on_replan(r).is_empty(), "no goal: nothing to replan");
    n.on_goal(goal(300, 8.0, 3.0));
    n.on_state(state(310, 1.0, 3.0, 0.0));
    let s = search(n.on_tick()).unwrap();
    n.on_search_done(run(&s), 0.1);
    assert_eq!(codes(&n.on_replan(ReplanRequest { header: header(700), ..r })), [PlanningStatus::ReplanAsked]);
    n.on_state(state(710, 3.0, 3.2, 0.0));
    let again = search(n.on_tick()).expect("replanned");
    assert_eq!((again.problem.start.x, again.problem.start.y), (3.0, 3.2));
}

/// Runs `s` with a small iteration budget (a goal behind a wall: it fails quickly).
fn fail(n: &mut PlanningNode, mut s: Search) -> Vec<Action> {
    let mut cfg = s.planner.config().clone();
    cfg.max_iterations = 300;
    s.planner = Planner::new(s.planner.robot().clone(), cfg, s.planner.checker().clone()).unwrap();
    let out = run(&s);
    assert!(out.result.is_err(), "no way through the wall");
    n.on_search_done(out, 0.1)
}

fn clear_request(actions: &[Action]) -> Option<ClearRequest> {
    actions.iter().find_map(|a| if let Action::Clear(c) = a { Some(*c) } else { None })
}

const S: u64 = 1_000_000_000;

#[test]
fn a_failed_search_runs_every_recovery_in_turn_then_gives_up() {
    let mut n = ready();
    // the robot drove 0.5 m forward to (1, 3); the goal lies behind a wall of the whole height
    for i in 0..=50 {
        n.on_state(state(210 + i, 0.5 + i as f64 * 0.01, 3.0, 0.5));
    }
    n.on_map(&map(250, 0.0));
    n.on_goal(goal(300, 8.0, 3.0));
    n.on_state(state(310, 1.0, 3.0, 0.0));
    let s = search(n.on_tick()).expect("the first search");
    assert!(s.planner.config().guidance.is_some());
    let first_seed = s.seed;
    // 1: unguided, twice the time, from the same start
    let out = fail(&mut n, s);
    assert_eq!(codes(&out), [PlanningStatus::RecoverUnguided]);
    let s = search(n.on_tick()).expect("the unguided search");
    assert!(s.planner.config().guidance.is_none() && s.problem.start.x == 1.0);
    assert_ne!(s.seed, first_seed, "each search its own seed");
    // 2: mapping is asked to forget around the robot; the search waits for the cleared map
    let out = fail(&mut n, s);
    assert_eq!(codes(&out), [PlanningStatus::RecoverClear]);
    let c = clear_request(&out).expect("a request to mapping");
    assert_eq!((c.x, c.y, c.radius), (1.0, 3.0, 2.0));
    n.on_state(state(S, 1.0, 3.0, 0.0));
    assert!(n.on_tick().is_empty(), "waiting for the cleared map");
    n.on_map(&map(S + 10, 0.0));
    let s = search(n.on_tick()).expect("a search on the cleared map");
    // 3: wait
    let out = fail(&mut n, s);
    assert_eq!(codes(&out), [PlanningStatus::RecoverWait]);
    n.on_state(state(3 * S, 1.0, 3.0, 0.0));
    assert!(n.on_tick().is_empty(), "3 s have not passed");
    n.on_state(state(4 * S + 20, 1.0, 3.0, 0.0));
    let s = search(n.on_tick()).expect("a search after the wait");
    // 4: back up along the path driven (0.5 m of it)
    let out = fail(&mut n, s);
    assert_eq!(codes(&out), [PlanningStatus::RecoverBackUp]);
    let back = published(&out).expect("the back-up").clone();
    assert!(back.info.recovery && back.points.iter().all(|p| p.v < 0.0), "a reverse, marked as a recovery");
    assert!((back.points.last().unwrap().x - 0.5).abs() < 0.03, "to where the path driven began: {:?}", back.points.last());
    assert!(n.on_tick().is_empty(), "the robot has not driven it yet");
    n.on_state(state(5 * S, 0.8, 3.0, -0.25));
    n.on_state(state(6 * S, 0.5, 3.0, 0.0));
    let s = search(n.on_tick()).expect("a search from the back-up's end");
    assert!((s.problem.start.x - 0.5).abs() < 1e-9);
    // 5: a turn by a short manoeuvre (facing the goal already: a quarter turn)
    let out = fail(&mut n, s);
    assert_eq!(codes(&out), [PlanningStatus::RecoverTurn]);
    let turn = search(out).expect("the turn's search");
    assert!((turn.problem.goal.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    let out = n.on_search_done(run(&turn), 0.1);
    assert_eq!(codes(&out), [PlanningStatus::TurnPublished]);
    let t = published(&out).expect("the turn").clone();
    assert!(t.info.recovery);
    let end = *t.points.last().unwrap();
    n.on_state(state(7 * S, 0.7, 3.2, 0.3));
    n.on_state(VehicleState { pose: Pose2 { x: end.x, y: end.y, theta: end.theta }, ..state(8 * S, 0.0, 0.0, 0.0) });
    let s = search(n.on_tick()).expect("a search from the turn's end");
    // 6: squeeze: the extra margin dropped, slowly
    let full = s.planner.robot().safety_margin;
    let out = fail(&mut n, s);
    assert_eq!(codes(&out), [PlanningStatus::RecoverSqueeze]);
    assert!(published(&out).is_some_and(|t| t.info.hold), "the robot holds at the turn's end");
    let s = search(n.on_tick()).expect("the squeezed search");
    assert!((s.planner.robot().safety_margin - (full - crate::EXTRA_MARGIN)).abs() < 1e-12);
    assert_eq!(s.planner.robot().v_max, n.s.recovery.squeeze_speed);
    // every recovery tried: given up, holding, with the reason
    let out = fail(&mut n, s);
    assert_eq!(codes(&out), [PlanningStatus::NoSolution]);
    let Some(Action::Status(r)) = out.iter().find(|a| matches!(a, Action::Status(_))) else { panic!() };
    assert!(r.reason.contains("Unguided, Clear, Wait, BackUp, Turn, Squeeze"), "{}", r.reason);
    assert!(n.on_tick().is_empty(), "given up");
}

#[test]
fn a_failure_where_the_sequence_began_goes_on_with_it_and_one_elsewhere_starts_it_again() {
    let mut n = ready();
    n.on_map(&map(250, 0.0));
    n.on_goal(goal(300, 8.0, 3.0));
    n.on_state(state(310, 1.0, 3.0, 0.0));
    let s = search(n.on_tick()).expect("the first search");
    assert_eq!(codes(&fail(&mut n, s)), [PlanningStatus::RecoverUnguided]);
    let s = search(n.on_tick()).expect("the unguided search");
    assert_eq!(codes(&fail(&mut n, s)), [PlanningStatus::RecoverClear]);
    // the wall forgotten: the search on the cleared map finds a way through
    n.on_state(state(S, 1.0, 3.0, 0.0));
    n.on_map(&map(S + 10, 9.0));
    let s = search(n.on_tick()).expect("the search on the cleared map");
    assert!(published(&n.on_search_done(run(&s), 0.1)).is_some());
    // found again a little further on: the sequence goes on with its next step
    n.on_state(state(2 * S, 1.6, 3.0, 0.5));
    assert_eq!(codes(&n.on_map(&map(2 * S + 10, 0.0))), [PlanningStatus::ReplanMapChanged]);
    n.on_state(state(2 * S + 20, 1.6, 3.0, 0.0));
    let s = search(n.on_tick()).expect("the replan");
    assert_eq!(codes(&fail(&mut n, s)), [PlanningStatus::RecoverWait], "not the first step again");
    // the way open after the wait: driven 3.1 m on and blocked there (more than the 3 m of
    // restart_distance from where the sequence began), something else: it starts again
    n.on_map(&map(3 * S, 9.0));
    n.on_state(state(6 * S, 1.6, 3.0, 0.0));
    let s = search(n.on_tick()).expect("the search after the wait");
    assert!(published(&n.on_search_done(run(&s), 0.1)).is_some());
    n.on_state(state(7 * S, 4.1, 3.0, 0.5));
    assert_eq!(codes(&n.on_map(&map(7 * S + 10, 0.0))), [PlanningStatus::ReplanMapChanged]);
    n.on_state(state(7 * S + 20, 4.1, 3.0, 0.0));
    let s = search(n.on_tick()).expect("the replan");
    assert_eq!(codes(&fail(&mut n, s)), [PlanningStatus::RecoverUnguided]);
}

#[test]
fn a_back_up_retraces_the_path_driven_past_an_obstacle_within_the_safety_margin() {
    // the robot drove along y = 3 from x = 1 to 3, past a cell beside its way that its real
    // footprint clears and its safety margin does not (a tight door, a corner the tracker cut)
    let mut st = settings();
    st.recovery.steps = vec![crate::recovery::Step::BackUp];
    let beside = |row: u32| move |r: u32, c: u32| c == 50 || (r == row && c == 23);
    let row = (31..40)
        .find(|&row| {
            let mut n = PlanningNode::new(st.clone());
            n.on_map(&grid(100, beside(row)));
            let full = n.newest_planner().unwrap().checker().clone();
            let real = CollisionChecker::new(full.world().clone(), st.robot.footprint);
            !full.is_valid(2.3, 3.0, 0.0) && (0..=200).all(|i| real.is_valid(1.0 + i as f64 * 0.01, 3.0, 0.0))
        })
        .expect("a row within the margin of the way only");
    let mut n = PlanningNode::new(st);
    n.on_map(&grid(100, beside(row)));
    for i in 0..=200 {
        n.on_state(state(200 + i, 1.0 + i as f64 * 0.01, 3.0, 0.5));
    }
    n.on_goal(goal(500, 8.0, 3.0));
    n.on_state(state(510, 3.0, 3.0, 0.0));
    let s = search(n.on_tick()).expect("the search");
    let out = fail(&mut n, s);
    assert_eq!(codes(&out), [PlanningStatus::RecoverBackUp]);
    let back = published(&out).expect("the back-up");
    let end = back.points.last().unwrap();
    assert!((end.x - 2.4).abs() < 0.03, "the whole 0.6 m, past the cell: {end:?}");
    // a map update: the back-up is checked as it was planned, with the real footprint
    assert!(published(&n.on_map(&grid(600, beside(row)))).is_none(), "no hold for the margin it passes within");
}

#[test]
fn a_door_as_narrow_as_the_robot_with_its_margins_is_squeezed_through_slowly() {
    // a wall at x = 5 with a door just too narrow for the footprint with both margins, wide
    // enough for the robot's own margin: found on the way, say (a crate half in the door)
    let mut st = settings();
    st.recovery.steps = vec![crate::recovery::Step::Squeeze];
    // at 5 cm: the wall's cells at x = 5 outside the door, 0.45 m from y = 2.8 (the footprint is
    // 0.3 m wide, 0.4 m with the robot's margin, 0.5 m with both)
    let door = |r: u32, c: u32| (c == 100 || c == 101) && !(56..65).contains(&r);
    let map = |stamp| grid_at(stamp, 0.05, door);
    let y = 3.025;
    let mut n = PlanningNode::new(st.clone());
    n.on_map(&map(100));
    let full = n.newest_planner().unwrap().checker().clone();
    let squeezed = CollisionChecker::new(full.world().clone(), st.robot.footprint.grown(st.robot.safety_margin - st.extra_margin));
    let through = |c: &CollisionChecker| (0..100).all(|i| c.is_valid(4.3 + i as f64 * 0.01, y, 0.0));
    assert!(!through(&full) && through(&squeezed), "the door fits the robot with its own margin only");
    n.on_state(state(200, 1.0, y, 0.0));
    n.on_goal(goal(300, 8.0, y));
    n.on_state(state(310, 1.0, y, 0.0));
    let s = search(n.on_tick()).expect("the search with both margins");
    let out = fail(&mut n, s);
    assert_eq!(codes(&out), [PlanningStatus::RecoverSqueeze]);
    let s = search(n.on_tick()).expect("the squeezed search");
    let out = n.on_search_done(run(&s), 0.1);
    assert_eq!(codes(&out), [PlanningStatus::Published]);
    let t = published(&out).expect("a way through the door");
    assert!(t.points.iter().all(|p| p.v.abs() <= st.recovery.squeeze_speed + 1e-9), "slowly");
    assert!(t.points.iter().any(|p| p.x > 5.5), "through the door");
    // checked as planned: a map update does not call it a collision
    assert!(published(&n.on_map(&map(400))).is_none(), "no hold for the margin it gave up");
}

/// A ready node that has driven half a metre east along y = 3 (something to back up along),
/// then was sent to (8, 3) and follows the way published from (1, 3).
fn following_after_half_a_metre() -> PlanningNode {
    let mut n = ready();
    for i in 0..=50 {
        n.on_state(state(210 + i, 0.5 + i as f64 * 0.01, 3.0, 0.5));
    }
    n.on_goal(goal(300, 8.0, 3.0));
    n.on_state(state(310, 1.0, 3.0, 0.0));
    let s = search(n.on_tick()).expect("the search");
    assert!(published(&n.on_search_done(run(&s), 0.1)).is_some(), "a way to the goal");
    n
}

#[test]
fn a_stuck_robot_backs_up_along_the_path_driven_before_the_replan() {
    let mut n = following_after_half_a_metre();
    let r = ReplanRequest { header: header(400), plan_id: 1, reason: ReplanReason::Stuck, attempt: 1, ..Default::default() };
    let out = n.on_replan(r);
    assert_eq!(codes(&out), [PlanningStatus::ReplanAsked, PlanningStatus::RecoverBackUp]);
    let back = published(&out).expect("the back-up");
    assert!(back.info.recovery && back.points.iter().all(|p| p.v < 0.0), "a reverse, marked as a recovery");
    assert!(n.on_tick().is_empty(), "the replan waits for the back-up's end");
    // any other request replans at once
    let mut n = ready();
    n.on_goal(goal(300, 8.0, 3.0));
    n.on_state(state(310, 1.0, 3.0, 0.0));
    let s = search(n.on_tick()).unwrap();
    n.on_search_done(run(&s), 0.1);
    let r = ReplanRequest { reason: ReplanReason::NoManoeuvre, ..r };
    assert_eq!(codes(&n.on_replan(r)), [PlanningStatus::ReplanAsked]);
}

#[test]
fn a_way_the_scan_blocks_trajectory_after_trajectory_is_backed_away_from_then_given_up() {
    let mut n = following_after_half_a_metre();
    let blocked = |stamp: u64, x: f64| ReplanRequest {
        header: header(stamp),
        pose: Pose2 { x, y: 3.0, theta: 0.0 },
        plan_id: 1,
        reason: ReplanReason::Blocked,
        attempt: 1,
        ..Default::default()
    };
    // the first ask replans as any other; the next from the same place backs up
    assert_eq!(codes(&n.on_replan(blocked(400, 1.0))), [PlanningStatus::ReplanAsked]);
    n.on_state(state(410, 1.0, 3.0, 0.0));
    let s = search(n.on_tick()).expect("the replan");
    assert!(published(&n.on_search_done(run(&s), 0.1)).is_some());
    let out = n.on_replan(blocked(500, 1.05));
    assert_eq!(codes(&out), [PlanningStatus::ReplanAsked, PlanningStatus::RecoverBackUp], "{out:?}");
    let said = out.iter().find_map(|a| match a {
        Action::Status(r) if r.code == PlanningStatus::RecoverBackUp => Some(r.reason.to_string()),
        _ => None,
    });
    assert!(said.as_ref().is_some_and(|r| r.contains("2 trajectories in a row")), "{said:?}");
    // asks from places apart do not add up
    let mut n2 = ready();
    n2.on_goal(goal(300, 8.0, 3.0));
    n2.on_state(state(310, 1.0, 3.0, 0.0));
    for (k, x) in [1.0, 1.5, 2.0, 2.5].into_iter().enumerate() {
        assert_eq!(codes(&n2.on_replan(blocked(400 + k as u64, x))), [PlanningStatus::ReplanAsked]);
    }
    // with the goal's recoveries spent, the goal is given up with the reason
    let mut st = settings();
    st.recovery.max_per_goal = 0;
    let mut n3 = PlanningNode::new(st);
    n3.on_map(&map(100, 0.0));
    n3.on_state(state(200, 1.0, 3.0, 0.0));
    n3.on_goal(goal(300, 8.0, 3.0));
    n3.on_replan(blocked(400, 1.0));
    let out = n3.on_replan(blocked(500, 1.0));
    assert!(codes(&out).contains(&PlanningStatus::NoSolution), "{out:?}");
}

#[test]
fn a_recovery_that_cannot_run_is_skipped_with_its_reason() {
    let mut st = settings();
    st.robot.reverse = false;
    st.recovery.steps = vec![crate::recovery::Step::BackUp];
    let mut n = PlanningNode::new(st);
    n.on_map(&map(100, 0.0));
    n.on_state(state(200, 1.0, 3.0, 0.0));
    n.on_goal(goal(300, 8.0, 3.0));
    n.on_state(state(310, 1.0, 3.0, 0.0));
    let s = search(n.on_tick()).unwrap();
    let out = fail(&mut n, s);
    assert_eq!(codes(&out), [PlanningStatus::RecoverySkipped, PlanningStatus::NoSolution]);
    let Some(Action::Status(r)) = out.first() else { panic!() };
    assert!(r.reason.contains("cannot reverse"), "{}", r.reason);
}

#[test]
fn a_goal_inside_an_obstacle_is_rejected() {
    let mut n = ready();
    n.on_map(&map(250, 0.0));
    n.on_goal(goal(300, 5.0, 3.0));
    n.on_state(state(310, 1.0, 3.0, 0.0));
    let out = n.on_tick();
    assert_eq!(codes(&out), [PlanningStatus::GoalRejected]);
    assert!(search(out).is_none() && n.on_tick().is_empty(), "and forgotten");
}

/// The first x along y = 3 (facing the wall at x = 5) where `collides` holds for the robot at
/// heading 0.
fn x_where(collides: impl Fn(f64) -> bool) -> f64 {
    (0..200).map(|i| 3.5 + i as f64 * 0.01).find(|&x| collides(x)).unwrap()
}

#[test]
fn a_start_within_the_margin_is_planned_from_the_margin_growing_back() {
    let mut n = PlanningNode::new(settings());
    n.on_map(&map(100, 0.0));
    let full = n.newest_planner().unwrap().checker().clone();
    let real = CollisionChecker::new(full.world().clone(), n.s.robot.footprint);
    // facing the wall, the full margin collides and the real footprint is free
    let x = x_where(|x| !full.is_valid(x, 3.0, 0.0));
    assert!(real.is_valid(x, 3.0, 0.0));
    n.on_goal(goal(150, 2.0, 3.0));
    n.on_state(state(200, x, 3.0, 0.0));
    let out = n.on_tick();
    assert_eq!(codes(&out), [PlanningStatus::StartInMargin, PlanningStatus::Planning]);
    let s = search(out).expect("planned out of the margin");
    assert_eq!(s.planner.checker().relief().len(), 1, "relief at the start only");
    assert_eq!(*s.planner.checker().footprint(), *full.footprint(), "the full margin beyond the zone");
    let out = n.on_search_done(run(&s), 0.1);
    let t = published(&out).expect("a trajectory");
    assert!((t.points[0].x - x).abs() < 1e-9, "from where the robot stands");
    // a map update that does not touch it: the trajectory stays (checked with the same relief)
    assert!(published(&n.on_map(&map(300, 0.0))).is_none(), "no hold for the start's own margin");
}

#[test]
fn a_goal_within_the_margin_is_planned_to_with_relief() {
    let mut n = PlanningNode::new(settings());
    n.on_map(&map(100, 0.0));
    let full = n.newest_planner().unwrap().checker().clone();
    let x = x_where(|x| !full.is_valid(x, 3.0, 0.0));
    n.on_goal(Goal { pos_tol: 0.1, ..goal(150, x, 3.0) });
    n.on_state(state(200, 1.0, 3.0, 0.0));
    let out = n.on_tick();
    assert_eq!(codes(&out), [PlanningStatus::GoalInMargin, PlanningStatus::Planning]);
    assert!(search(out).is_some());
}

#[test]
fn a_start_whose_real_footprint_collides_waits_for_a_map_that_clears_it() {
    let mut n = PlanningNode::new(settings());
    n.on_map(&map(100, 0.0));
    let real = CollisionChecker::new(n.newest_planner().unwrap().checker().world().clone(), n.s.robot.footprint);
    let x = x_where(|x| !real.is_valid(x, 3.0, 0.0));
    n.on_goal(goal(150, 2.0, 3.0));
    n.on_state(state(200, x, 3.0, 0.0));
    let out = n.on_tick();
    assert_eq!(codes(&out), [PlanningStatus::StartBlocked]);
    assert!(search(out).is_none());
    n.on_state(state(1_000_000_000, x, 3.0, 0.0));
    assert!(n.on_tick().is_empty(), "waiting, quietly");
    // mapping cleared what it had found under the robot: planned
    n.on_map(&map(1_100_000_000, 9.0));
    n.on_state(state(1_110_000_000, x, 3.0, 0.0));
    let out = n.on_tick();
    assert_eq!(codes(&out), [PlanningStatus::Planning], "{out:?}");
    // the same without a map that clears it: refused after the wait, with the reason
    let mut m = PlanningNode::new(settings());
    m.on_map(&map(100, 0.0));
    m.on_goal(goal(150, 2.0, 3.0));
    m.on_state(state(200, x, 3.0, 0.0));
    assert_eq!(codes(&m.on_tick()), [PlanningStatus::StartBlocked]);
    m.on_map(&map(1_000_000_000, 0.0));
    assert!(m.on_tick().is_empty(), "a newer map that still holds it: waiting on");
    m.on_state(state(2_100_000_000, x, 3.0, 0.0));
    let out = m.on_tick();
    assert_eq!(codes(&out), [PlanningStatus::GoalRejected]);
    let Some(Action::Status(r)) = out.first() else { panic!() };
    assert!(r.reason.contains("real footprint"), "{}", r.reason);
    assert!(m.on_tick().is_empty(), "and forgotten");
}

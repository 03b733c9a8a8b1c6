//! The Zenoh access rules `merlin certs` writes: for one robot that listens itself, and for a
//! fleet's router. Subjects are certificates' common names; everything not allowed is denied.
//!
//! Zenoh allows a declaration or a query only when a rule's key expression *includes* the one
//! asked for, so what a monitor may ask with a wildcard (`merlin/*/state`) is allowed on
//! `merlin/**`, while the data that flows back (puts, replies) is allowed per robot. Behind a
//! router the robot sees only the router's certificate, so the router is where a fleet's rules
//! live: robot A's operator cannot command robot B, a robot publishes under its own keys only,
//! a monitor reads every robot and writes nothing.

use serde_json::{Value, json};

/// The robot's own certificate (one robot, listening itself).
pub const ROBOT: &str = "robot";
/// The operator of a single robot: may also send goals, teleop commands and e-stops.
pub const OPERATOR: &str = "operator";
/// A monitor: reads every robot's data, writes nothing.
pub const MONITOR: &str = "monitor";
/// The fleet's router.
pub const ROUTER: &str = "router";

/// Robot `id`'s certificate in a fleet.
pub fn fleet_robot(id: &str) -> String {
    format!("robot-{id}")
}

/// The certificate of robot `id`'s operator in a fleet.
pub fn fleet_operator(id: &str) -> String {
    format!("operator-{id}")
}

/// The keys an operator may put on: goals, teleop commands, e-stops.
fn commands(robot_id: &str) -> Vec<String> {
    ["goal", "teleop", "estop"].iter().map(|t| format!("merlin/{robot_id}/{t}")).collect()
}

fn rule(id: &str, messages: &[&str], flow: &str, keys: Vec<String>) -> Value {
    json!({ "id": id, "messages": messages, "flows": [flow], "permission": "allow", "key_exprs": keys })
}

fn acl(rules: Vec<Value>, subjects: Vec<Value>, policies: Vec<Value>) -> Value {
    json!({ "enabled": true, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies })
}

fn subject(common_name: &str) -> Value {
    json!({ "id": common_name, "cert_common_names": [common_name] })
}

fn policy(subject: &str, rules: &[&str]) -> Value {
    json!({ "id": subject, "rules": rules, "subjects": [subject] })
}

/// The rules of one robot whose gateway listens itself: a monitor may subscribe (with any key
/// expression, wildcards included) and query, and receives what the robot publishes under
/// `merlin/<robot_id>/**`; an operator may also put goals, teleop commands and e-stops.
pub fn robot(robot_id: &str) -> Value {
    let own = vec![format!("merlin/{robot_id}/**")];
    let any = vec!["merlin/**".to_string()];
    acl(
        vec![
            rule("data-out", &["put", "delete", "reply"], "egress", own.clone()),
            rule("declarations-out", &["declare_subscriber", "declare_queryable"], "egress", own),
            rule("ask", &["declare_subscriber", "query"], "ingress", any),
            rule("command-in", &["put"], "ingress", commands(robot_id)),
        ],
        vec![subject(OPERATOR), subject(MONITOR)],
        vec![
            policy(OPERATOR, &["data-out", "declarations-out", "ask", "command-in"]),
            policy(MONITOR, &["data-out", "declarations-out", "ask"]),
        ],
    )
}

/// The rules of a fleet's router for `robots`: robot `r` (certificate `robot-r`) publishes,
/// declares and answers under `merlin/r/**` only and receives what is put there; operator `r`
/// (`operator-r`) reads robot `r` and puts its goals, teleop commands and e-stops, nothing of
/// another robot; the monitor (`monitor`) asks anything under `merlin/**`, receives every robot's
/// data and puts nothing. Declarations and queries go out to everyone with a role (a monitor's
/// `merlin/*/map` reaches every robot, and each answers for itself).
pub fn router(robots: &[String]) -> Value {
    let any = || vec!["merlin/**".to_string()];
    let mut rules = vec![
        rule("declarations-out", &["declare_subscriber", "declare_queryable", "query"], "egress", any()),
        rule("monitor-ask", &["declare_subscriber", "query"], "ingress", any()),
        rule("monitor-data", &["put", "delete", "reply"], "egress", any()),
    ];
    let (mut subjects, mut policies) =
        (vec![subject(MONITOR)], vec![policy(MONITOR, &["monitor-ask", "monitor-data", "declarations-out"])]);
    for r in robots {
        let own = vec![format!("merlin/{r}/**")];
        let (robot, operator) = (fleet_robot(r), fleet_operator(r));
        let ids = [format!("{robot}-in"), format!("{r}-data"), format!("{operator}-command"), format!("{operator}-ask")];
        rules.push(rule(&ids[0], &["put", "delete", "declare_subscriber", "declare_queryable", "reply", "query"], "ingress", own.clone()));
        rules.push(rule(&ids[1], &["put", "delete", "reply"], "egress", own.clone()));
        rules.push(rule(&ids[2], &["put", "declare_queryable", "reply"], "ingress", commands(r)));
        rules.push(rule(&ids[3], &["declare_subscriber", "query"], "ingress", own));
        subjects.extend([subject(&robot), subject(&operator)]);
        policies.push(policy(&robot, &[&ids[0], &ids[1], "declarations-out"]));
        policies.push(policy(&operator, &[&ids[2], &ids[3], &ids[1], "declarations-out"]));
    }
    acl(rules, subjects, policies)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rules_of<'a>(acl: &'a Value, subject: &str) -> Vec<&'a Value> {
        let policy = acl["policies"].as_array().unwrap().iter().find(|p| p["subjects"][0] == subject).unwrap();
        let ids: Vec<&str> = policy["rules"].as_array().unwrap().iter().map(|r| r.as_str().unwrap()).collect();
        acl["rules"].as_array().unwrap().iter().filter(|r| ids.contains(&r["id"].as_str().unwrap())).collect()
    }

    /// Whether `subject` may send `message` (ingress) on exactly `key` (the rule's keys listed).
    fn may_put(acl: &Value, subject: &str, key: &str) -> bool {
        rules_of(acl, subject).iter().any(|r| {
            r["flows"][0] == "ingress"
                && r["messages"].as_array().unwrap().iter().any(|m| m == "put")
                && r["key_exprs"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|k| k == key || k.as_str().unwrap().strip_suffix("/**").is_some_and(|p| key.starts_with(p)))
        })
    }

    #[test]
    fn in_a_fleet_an_operator_commands_its_own_robot_only_and_a_monitor_nothing() {
        let acl = router(&["a".into(), "b".into()]);
        assert!(may_put(&acl, "operator-a", "merlin/a/goal"));
        assert!(!may_put(&acl, "operator-a", "merlin/b/goal"));
        assert!(!may_put(&acl, "operator-a", "merlin/a/state"), "an operator cannot forge the robot's data");
        assert!(may_put(&acl, "robot-b", "merlin/b/state"));
        assert!(!may_put(&acl, "robot-b", "merlin/a/state"), "a robot publishes under its own keys");
        assert!(!may_put(&acl, MONITOR, "merlin/a/goal"));
        assert_eq!(acl["default_permission"], "deny");
    }

    #[test]
    fn a_wildcard_subscription_is_allowed_by_a_rule_that_includes_it() {
        for acl in [robot("rover7"), router(&["rover7".into()])] {
            let asks = rules_of(&acl, MONITOR)
                .into_iter()
                .filter(|r| r["flows"][0] == "ingress" && r["messages"].as_array().unwrap().iter().any(|m| m == "declare_subscriber"))
                .flat_map(|r| r["key_exprs"].as_array().unwrap().clone())
                .collect::<Vec<_>>();
            assert_eq!(asks, vec![json!("merlin/**")], "merlin/*/state is included only by merlin/** (or merlin/*/**)");
        }
    }
}

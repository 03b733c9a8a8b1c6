//! Fuzzing entry point of the network decoder: arbitrary bytes as the CBOR of every message
//! type, as the gateway and every Zenoh subscriber receive them. Decoding must return, never
//! panic; a decoded message goes through its check at the door ([`crate::validate`]) and must
//! encode to bytes that decode to the same message again (compared as CBOR, so NaN compares
//! equal to itself). The cargo-fuzz target in `components/fuzz` calls it, and so does the corpus
//! replay that runs in CI.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::messages::{
    ClearRequest, DriveCommand, EStop, Goal, Grid, Heartbeat, ParticleCloud, PlanTree, PoseEstimate, ReplanRequest, Scan, Status,
    TrackingState, Trajectory, VehicleState,
};

fn cbor<T: Serialize>(m: &T) -> Vec<u8> {
    let mut out = Vec::new();
    // writing to memory: the only error is one of the value's own Serialize, which merlin's
    // messages do not have
    let _ = ciborium::into_writer(m, &mut out);
    out
}

/// Decodes `data` as a `T`; when it is one, checks it with `check` and that it survives a round
/// trip. Panics only on a broken round trip, which is the bug a fuzzer is after.
fn one<T: Serialize + DeserializeOwned>(data: &[u8], check: impl Fn(&T)) {
    let Ok(m) = ciborium::from_reader::<T, _>(data) else { return };
    check(&m);
    let bytes = cbor(&m);
    let back: T = ciborium::from_reader(bytes.as_slice())
        .unwrap_or_else(|e| panic!("{}: re-encoded message does not decode: {e}", std::any::type_name::<T>()));
    assert_eq!(cbor(&back), bytes, "{}: round trip changed the message", std::any::type_name::<T>());
}

/// Feeds `data` to the decoder of every message type.
pub fn cbor_message(data: &[u8]) {
    one::<Goal>(data, |m| {
        let _ = m.validate();
    });
    one::<VehicleState>(data, |m| {
        let _ = m.validate();
    });
    one::<DriveCommand>(data, |m| {
        let _ = m.validate(1.0, 0.5);
    });
    one::<Grid>(data, |m| {
        let _ = m.info.validate(m.cells.len());
    });
    one::<Scan>(data, |m| {
        let _ = m.info.validate();
    });
    one::<PlanTree>(data, |m| {
        let _ = m.validate();
    });
    one::<ParticleCloud>(data, |m| {
        let _ = m.validate();
    });
    one::<Trajectory>(data, |m| {
        let _ = m.validate(1.0, 0.5);
    });
    one::<ReplanRequest>(data, |m| {
        let _ = m.validate();
    });
    one::<ClearRequest>(data, |m| {
        let _ = m.validate();
    });
    one::<PoseEstimate>(data, |m| {
        let _ = m.validate();
    });
    one::<EStop>(data, |m| {
        let _ = m.validate();
    });
    one::<TrackingState>(data, |_| {});
    one::<Status>(data, |_| {});
    one::<Heartbeat>(data, |_| {});
}

/// One mutation of a seed input: each edit is (where, as a fraction of the length in
/// [0, 1), a byte, and 0 = XOR the byte there, 1 = insert it, 2 = remove the byte there); then the
/// input is cut to `cut` (a fraction) when given. The corpus replay tests mutate seeds with it.
pub fn mutate(seed: &[u8], edits: &[(f64, u8, u8)], cut: Option<f64>) -> Vec<u8> {
    let mut data = seed.to_vec();
    let at = |f: f64, n: usize| ((f.clamp(0.0, 1.0) * n as f64) as usize).min(n.saturating_sub(1));
    for &(f, byte, op) in edits {
        match op {
            0 if !data.is_empty() => {
                let i = at(f, data.len());
                data[i] ^= byte.max(1);
            }
            1 => {
                let i = at(f, data.len() + 1);
                data.insert(i, byte);
            }
            2 if !data.is_empty() => {
                let i = at(f, data.len());
                data.remove(i);
            }
            _ => {}
        }
    }
    if let Some(c) = cut {
        let n = at(c, data.len() + 1);
        data.truncate(n);
    }
    data
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutations_do_what_they_say() {
        let s = b"abcd";
        assert_eq!(mutate(s, &[], None), s.to_vec());
        assert_eq!(mutate(s, &[(0.0, 1, 0)], None), b"`bcd".to_vec(), "XOR of the first byte");
        assert_eq!(mutate(s, &[(1.0, b'!', 1)], None), b"abcd!".to_vec(), "insert at the end");
        assert_eq!(mutate(s, &[(0.5, 0, 2)], None), b"abd".to_vec(), "remove the third byte");
        assert_eq!(mutate(s, &[], Some(0.5)), b"ab".to_vec(), "cut in half");
        assert!(mutate(b"", &[(0.3, 7, 0), (0.3, 7, 2)], Some(0.9)).is_empty());
    }
}

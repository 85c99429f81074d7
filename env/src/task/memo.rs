//! A memo of the two things an episode builds from its parameters alone: the plant at its
//! default posture ([`Plant::new`]: the joint ranges' scan, the substep rule's bounds over
//! the joint ranges) and the reference ([`Reference::new`]: the inverse kinematics of
//! every point of the line). Both are pure functions of their inputs, and together they
//! cost some 9 million instructions, as much as 60 control steps in free space: a batch
//! whose episodes end and reset together spent most of its time there. A reset with the
//! parameters of a recent one (the same scenario without randomisation, or a training
//! scenario whose draw repeats) clones them from here instead: bit-identical, since a
//! clone is what a rebuild would give.
//!
//! The key is the `Debug` text of the inputs (shortest round-trip digits for every
//! `f64`, so two inputs share a key only if every field has the same bits, or both are
//! NaN, which validation refuses), looked up by its hash and compared in full.

use super::reference::{LineSpec, Reference};
use crate::params::PlantParams;
use crate::plant::Plant;
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::sync::Mutex;

/// Entries kept (the most recently used; a plant and its reference take about 20 kB).
const ENTRIES: usize = 32;

struct Entry {
    hash: u64,
    key: String,
    plant: Plant,
    reference: Reference,
}

static MEMO: Mutex<Vec<Entry>> = Mutex::new(Vec::new());

/// What [`Reference::new`] reads besides the plant: the line, the settle time, s, and the
/// joint margin, rad.
pub(crate) struct ReferenceInputs<'a> {
    pub(crate) line: &'a LineSpec,
    pub(crate) settle_s: f64,
    pub(crate) margin_rad: f64,
}

/// The plant of `params` at its default posture and the reference of `r` on it, from the
/// memo or built by `build` (and then remembered). An error of `build` is returned and
/// nothing is remembered.
pub(crate) fn plant_and_reference<E>(
    params: &PlantParams,
    r: &ReferenceInputs<'_>,
    build: impl FnOnce() -> Result<(Plant, Reference), E>,
) -> Result<(Plant, Reference), E> {
    let key = format!(
        "{params:?}|{:?}|{:#x}|{:#x}",
        r.line,
        r.settle_s.to_bits(),
        r.margin_rad.to_bits()
    );
    let mut h = DefaultHasher::new();
    key.hash(&mut h);
    let hash = h.finish();
    {
        let mut memo = MEMO.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(i) = memo.iter().position(|e| e.hash == hash && e.key == key) {
            let e = memo.remove(i);
            let out = (e.plant.clone(), e.reference.clone());
            memo.push(e);
            return Ok(out);
        }
    }
    let (plant, reference) = build()?;
    let mut memo = MEMO.lock().unwrap_or_else(|p| p.into_inner());
    // Another thread may have built the same entry meanwhile: it is kept once.
    if memo.iter().any(|e| e.hash == hash && e.key == key) {
        return Ok((plant, reference));
    }
    if memo.len() >= ENTRIES {
        memo.remove(0);
    }
    memo.push(Entry {
        hash,
        key,
        plant: plant.clone(),
        reference: reference.clone(),
    });
    Ok((plant, reference))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::Scenario;
    use std::cell::Cell;

    fn build(
        sc: &Scenario,
        params: &PlantParams,
        calls: &Cell<u32>,
    ) -> Result<(Plant, Reference), String> {
        calls.set(calls.get() + 1);
        let plant = Plant::new(params.clone()).map_err(|e| e.to_string())?;
        let reference = Reference::new(
            &sc.line,
            plant.front(),
            plant.linkage(),
            plant.control_period(),
            sc.settle_s,
            0.0,
        )
        .map_err(|e| e.to_string())?;
        Ok((plant, reference))
    }

    /// The second request with the same inputs is answered from the memo, equal to what a
    /// build gives; one field's last bit changed is a new entry.
    #[test]
    fn the_same_inputs_are_built_once_and_an_ulp_apart_are_not() {
        let sc = Scenario::preset("free-p30").unwrap();
        let mut params = PlantParams::default();
        // A payload no other test uses, so that no other test's entry answers.
        params.mechanics.payload_kg = 123.456;
        let r = ReferenceInputs {
            line: &sc.line,
            settle_s: sc.settle_s,
            margin_rad: 0.0,
        };
        let calls = Cell::new(0);
        let a = plant_and_reference(&params, &r, || build(&sc, &params, &calls)).unwrap();
        let b = plant_and_reference(&params, &r, || build(&sc, &params, &calls)).unwrap();
        assert_eq!(calls.get(), 1, "the second request was built again");
        assert_eq!(a.1, b.1);
        assert_eq!(a.0.state(), b.0.state());
        let fresh = build(&sc, &params, &Cell::new(0)).unwrap();
        assert_eq!(fresh.1, b.1);
        assert_eq!(fresh.0.state(), b.0.state());
        params.mechanics.payload_kg = f64::from_bits(123.456f64.to_bits() + 1);
        let c = plant_and_reference(&params, &r, || build(&sc, &params, &calls)).unwrap();
        assert_eq!(
            calls.get(),
            2,
            "an input one ulp apart was answered from the memo"
        );
        assert_eq!(
            c.0.params().mechanics.payload_kg,
            params.mechanics.payload_kg
        );
    }
}

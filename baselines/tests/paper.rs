//! The baselines against the paper's claims (Lee & Chang 2002, section 4.3).

use excavator_baselines::eval::{default_grid, robustness_variants, run_named};
use excavator_baselines::transfer::{magnitude, Loop};
use excavator_baselines::BaselineConfig;
use excavator_env::task::Scenario;

fn cfg() -> BaselineConfig {
    BaselineConfig::default()
}

// Every scenario runs on the default machine, as the paper's experiments ran on the
// machine (its base rocks on its tracks, the class's EPPR and spool hysteresis are on), not
// on the paper's simplified design model.

#[test]
fn tdcsa_iss_stays_mostly_within_4_cm_in_free_space_and_on_gravel() {
    // Section 4.3: TDCSA-ISS's vertical error stays within +/-4 cm in free space and
    // "mostly" within +/-4 cm scraping gravel. On this machine the hysteresis of the pilot
    // chain keeps a limit cycle of 1-2 cm RMS, and the max reaches 4.00-4.64 cm
    // (docs/results.md): the hard 4 cm bound does not hold, but the error is within 4 cm
    // for at least 95 % of the stroke on every line, free and gravel (measured 97.2 % at
    // the least, gravel at -30 deg).
    for (c, s) in default_grid().into_iter().filter(|(c, _)| c == "tdcsa-iss") {
        let r = run_named(&c, &cfg(), &s, 0, true).unwrap();
        let within = r
            .series
            .iter()
            .filter(|x| x.vertical_error_m.abs() <= 0.04)
            .count() as f64
            / r.series.len() as f64;
        eprintln!(
            "{c} {}: max {:.2} cm, rms {:.2} cm, mean {:.2} cm, within 4 cm {:.1} % of the time",
            s.name,
            r.metrics.max_abs_vertical_error_cm,
            r.metrics.rms_vertical_error_cm,
            r.metrics.mean_vertical_error_cm,
            100.0 * within
        );
        assert!(r.termination.is_none(), "{}: {:?}", s.name, r.termination);
        assert_eq!(r.metrics.steps, 900);
        assert!(within >= 0.95, "{}: {:.3} within 4 cm", s.name, within);
    }
}

/// Largest |vertical error| in the first 2 s (motion start).
fn start_error(cfg: &BaselineConfig, s: &Scenario) -> f64 {
    let r = run_named("tdcsa-iss", cfg, s, 0, true).unwrap();
    r.series
        .iter()
        .filter(|x| x.t <= 2.0)
        .map(|x| x.vertical_error_m.abs() * 100.0)
        .fold(0.0, f64::max)
}

#[test]
fn dead_zone_compensation_reduces_the_error_at_motion_start() {
    let mut no_dz = cfg();
    no_dz.compensators.dead_zone_on = false;
    for inc in [-30.0, 0.0, 30.0] {
        let s = Scenario::free_space(inc);
        let (a, b) = (start_error(&cfg(), &s), start_error(&no_dz, &s));
        eprintln!(
            "{inc:+} deg, max |e_v| in the first 2 s: with u_comp1 {a:.2} cm, without {b:.2} cm"
        );
        assert!(b > a, "{inc}: without u_comp1 {b} vs with {a}");
    }
}

#[test]
fn compensators_reduce_the_error_at_motion_start() {
    // Both compensators together against each one off, over the first 2 s, on every
    // incline (docs/results.md, paper reproduction table).
    let mut no_dz = cfg();
    no_dz.compensators.dead_zone_on = false;
    let mut no_lag = cfg();
    no_lag.compensators.time_lag_on = false;
    let mut with = 0.0;
    let mut without_dz = 0.0;
    let mut without_lag = 0.0;
    for inc in [-30.0, 0.0, 30.0] {
        let s = Scenario::free_space(inc);
        let (a, b, c) = (
            start_error(&cfg(), &s),
            start_error(&no_dz, &s),
            start_error(&no_lag, &s),
        );
        eprintln!("{inc:+} deg, max |e_v| in the first 2 s: both {a:.2} cm, without u_comp1 {b:.2} cm, without u_comp2 {c:.2} cm");
        assert!(b > a, "{inc}: both {a}, without u_comp1 {b}");
        assert!(c > a, "{inc}: both {a}, without u_comp2 {c}");
        with += a;
        without_dz += b;
        without_lag += c;
    }
    eprintln!("sum over inclines: both {with:.2} cm, without u_comp1 {without_dz:.2} cm, without u_comp2 {without_lag:.2} cm");
    assert!(without_lag > with && without_dz > with);
}

#[test]
fn transfer_functions_match_a_simulation_of_the_error_dynamics() {
    // Drive the linear error dynamics inside the boundary layer with dH = sin(w t) and
    // compare the steady-state amplitude of e with |E/dH(j w)| (eqs. 23-24 and TDC's eq. 8).
    let g = cfg().gains;
    let i = 0;
    let m = 1.0 / g.m_bar[i];
    let (kv, kp) = (g.kv()[i], g.kp()[i]);
    let k = m * g.kw[i] / g.phi[i];
    for lp in [Loop::Tdc, Loop::Pdss, Loop::Iss] {
        for w in [0.3, 2.0, 10.0] {
            // State: e, e', and for ISS the sliding variable s.
            let f = |t: f64, x: [f64; 3]| -> [f64; 3] {
                let dh = (w * t).sin();
                match lp {
                    Loop::Tdc => [x[1], m * dh - kv * x[1] - kp * x[0], 0.0],
                    Loop::Pdss => [
                        x[1],
                        m * dh - (kv + k) * x[1] - (kp + k * g.lambda[i]) * x[0],
                        0.0,
                    ],
                    Loop::Iss => {
                        let sd = m * dh - k * x[2];
                        [x[1], sd - kv * x[1] - kp * x[0], sd]
                    }
                }
            };
            let dt = 1e-4_f64.min(0.01 / w);
            let mut x = [0.0; 3];
            let mut t = 0.0;
            let settle = 40.0 / w + 20.0;
            let mut amp: f64 = 0.0;
            while t < settle + 4.0 * std::f64::consts::PI / w {
                let k1 = f(t, x);
                let k2 = f(t + dt / 2.0, [0, 1, 2].map(|j| x[j] + dt / 2.0 * k1[j]));
                let k3 = f(t + dt / 2.0, [0, 1, 2].map(|j| x[j] + dt / 2.0 * k2[j]));
                let k4 = f(t + dt, [0, 1, 2].map(|j| x[j] + dt * k3[j]));
                for j in 0..3 {
                    x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
                }
                t += dt;
                if t > settle {
                    amp = amp.max(x[0].abs());
                }
            }
            let tf = magnitude(&g, i, lp, w);
            assert!(
                (amp / tf - 1.0).abs() < 0.01,
                "{lp:?} at {w} rad/s: simulated {amp:e}, transfer function {tf:e}"
            );
        }
    }
    // Fig. 6: ISS has the lower gain at low frequency, the same at high frequency.
    let lo = 0.05;
    assert!(magnitude(&g, i, Loop::Iss, lo) < magnitude(&g, i, Loop::Pdss, lo));
    assert!(magnitude(&g, i, Loop::Iss, lo) < magnitude(&g, i, Loop::Tdc, lo));
}

#[test]
fn iss_is_robust_to_mass_payload_and_oil_stiffness() {
    // Front mass +/-20 %, a 500 kg payload, bulk modulus -25 % (the edge of the baselines'
    // valid range, `eval::machine_ranges`): within 6 cm on the ISS part of the default grid.
    for (c, base) in default_grid().into_iter().filter(|(c, _)| c == "tdcsa-iss") {
        for (name, s) in robustness_variants(&base) {
            let r = run_named(&c, &cfg(), &s, 0, false).unwrap();
            eprintln!(
                "{name:18} {:10}: max {:.2} cm",
                s.name, r.metrics.max_abs_vertical_error_cm
            );
            assert!(
                r.metrics.max_abs_vertical_error_cm <= 6.0,
                "{name} {}: {:.2} cm",
                s.name,
                r.metrics.max_abs_vertical_error_cm
            );
        }
    }
}

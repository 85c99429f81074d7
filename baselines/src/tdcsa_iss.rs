//! TDC with switching action on the integral sliding surface (eq. 11, the paper's
//! contribution): `u = [TDC law] + Kw sat(s / phi)` with
//! `s = e' + Kv e + Kp int_0^t e dt - e'(0) - Kv e(0)`, so `s(0) = 0` and `s' = 0` is the
//! desired error dynamics. Inside the boundary layer a constant TDE error is driven out of
//! `e` and of its integral (eq. 24).

use crate::gains::BaselineConfig;
use crate::tdc::TdcCore;
use crate::{sat, ControlInput, ControlOutput, Controller, Diagnostics};

/// TDCSA with the integral sliding surface.
#[derive(Debug, Clone)]
pub struct TdcsaIss {
    core: TdcCore,
    integral: [f64; 3],
    s0: Option<[f64; 3]>,
}

impl TdcsaIss {
    /// New controller.
    pub fn new(cfg: BaselineConfig, dt: f64) -> Self {
        Self { core: TdcCore::new(cfg, dt), integral: [0.0; 3], s0: None }
    }
}

impl Controller for TdcsaIss {
    fn name(&self) -> &'static str {
        "tdcsa-iss"
    }
    fn applied(&mut self, u: [f64; 3]) {
        self.core.applied(u);
    }
    fn reset(&mut self) {
        self.core.reset();
        self.integral = [0.0; 3];
        self.s0 = None;
    }
    fn update(&mut self, inp: &ControlInput) -> ControlOutput {
        let t = self.core.terms(inp);
        let g = &self.core.cfg.gains;
        let (kv, kp) = (g.kv(), g.kp());
        let s0 = *self.s0.get_or_insert([0, 1, 2].map(|i| t.ed[i] + kv[i] * t.e[i]));
        let mut diag = Diagnostics { tde: t.tde, error: t.e, ..Default::default() };
        let mut u_law = [0.0; 3];
        for i in 0..3 {
            self.integral[i] += t.e[i] * self.core.dt;
            let s = t.ed[i] + kv[i] * t.e[i] + kp[i] * self.integral[i] - s0[i];
            let sw = g.kw[i] * sat(s / g.phi[i]);
            diag.sliding[i] = s;
            diag.switching[i] = sw;
            u_law[i] = t.nominal[i] + t.tde[i] + sw;
        }
        self.core.finish(inp, u_law, diag)
    }
}

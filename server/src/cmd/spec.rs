//! `Spec`: the observation and action layouts, the control period, the limits, the
//! declared ranges of the scenario fields.

use crate::admission::CONTROL_PERIOD_S;
use crate::server::Sessions;
use excavator_env::task::{OBSERVATION_LAYOUT, SURFACE_AHEAD_LAYOUT};
use excavator_protocol::{
    Admission, Field, ResponseBody, Spec, MAX_MESSAGE_BYTES, PROTOCOL_VERSION,
};

fn field((name, unit, low, high): &(&str, &str, f64, f64)) -> Field {
    Field {
        name: (*name).into(),
        unit: (*unit).into(),
        low: *low,
        high: *high,
    }
}

impl Sessions {
    pub(crate) fn on_spec(&self) -> ResponseBody {
        let observation = OBSERVATION_LAYOUT.iter().map(field).collect();
        let action = ["u_boom", "u_arm", "u_bucket"]
            .iter()
            .map(|n| Field {
                name: (*n).into(),
                unit: "1 (valve command in direct mode; in residual mode see `residual`)".into(),
                low: -1.0,
                high: 1.0,
            })
            .collect();
        let a = &self.limits.admission;
        ResponseBody::Spec(Spec {
            protocol_version: PROTOCOL_VERSION,
            server_id: self.server_id.clone(),
            dt: CONTROL_PERIOD_S,
            observation,
            action,
            residual: self.limits.residual.layout().iter().map(field).collect(),
            max_sessions: self.limits.max_sessions as u64,
            max_batch: self.limits.max_batch as u64,
            max_message_bytes: MAX_MESSAGE_BYTES as u64,
            session_ttl_s: self.limits.session_ttl_s,
            admission: Admission {
                max_scenario_bytes: a.max_scenario_bytes as u64,
                max_name_bytes: a.max_name_bytes as u64,
                max_episode_s: a.max_episode_s,
                max_substeps: a.max_substeps as u64,
            },
            light_queue: self.limits.light_queue as u64,
            heavy_queue: self.limits.heavy_queue as u64,
            max_sessions_per_client: self.limits.max_sessions_per_client as u64,
            max_in_flight_per_client: self.limits.max_in_flight_per_client as u64,
            ranges: crate::ranges::served_ranges(a),
            surface_ahead: SURFACE_AHEAD_LAYOUT.iter().map(field).collect(),
        })
    }
}

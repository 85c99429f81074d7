//! `CreateSession`: a new session and its first episode.

use crate::fair::ClientId;
use crate::reply::{err, reset_reply};
use crate::server::Sessions;
use crate::session::Session;
use crate::table::{Entry, Full};
use excavator_protocol::{ActionMode, ErrorKind, ResponseBody};

impl Sessions {
    fn full(&self, why: Full) -> ResponseBody {
        match why {
            Full::Server => err(
                ErrorKind::ServerFull,
                format!("server full: {} sessions", self.limits.max_sessions),
            ),
            Full::Client => err(
                ErrorKind::QuotaExceeded,
                format!(
                    "this client holds its most sessions ({}, max_sessions_per_client): close one first",
                    self.limits.max_sessions_per_client
                ),
            ),
        }
    }

    pub(crate) fn on_create(
        &self,
        client: &ClientId,
        scenario_json: &str,
        mode: ActionMode,
        seed: u64,
        now_s: f64,
    ) -> ResponseBody {
        // Checked before the episode is built (cheap refusal), and again at the insert.
        if let Err(why) = self.table.room_for(client) {
            return self.full(why);
        }
        let adm = &self.limits.admission;
        let built = adm.scenario(scenario_json).and_then(|sc| {
            if let Some(h) = &self.hook {
                h(seed);
            }
            adm.episode(sc, seed)
        });
        let (episode, obs) = match built {
            Ok(x) => x,
            Err(e) => return ResponseBody::Error(e),
        };
        let reply = reset_reply(&episode, &obs);
        let session = Session::new(episode, mode, seed, &self.baseline, self.limits.residual);
        match self
            .table
            .insert(Entry::new(session, mode, client.clone(), now_s), now_s)
        {
            Ok(id) => ResponseBody::Created {
                session: id,
                episode: reply,
            },
            Err(why) => self.full(why),
        }
    }
}

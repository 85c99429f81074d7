//! `ListSessions`: the asking client's sessions (no other client's), with their ids,
//! scenarios, modes, steps, sequence numbers and idle times, sorted by scenario then idle
//! time.

use crate::fair::ClientId;

use crate::reply::err;
use crate::server::Sessions;
use excavator_protocol::{ErrorKind, ResponseBody, MAX_MESSAGE_BYTES};

impl Sessions {
    pub(crate) fn on_list(&self, client: &ClientId, now_s: f64) -> ResponseBody {
        let mut v = self.table.infos(client, now_s);
        let bound = self.bounds.list(v.len());
        if bound > MAX_MESSAGE_BYTES {
            return err(ErrorKind::ReplyTooLarge, format!("a list of {} sessions could take {bound} bytes, more than the {MAX_MESSAGE_BYTES}-byte limit", v.len()));
        }
        v.sort_by(|a, b| {
            a.scenario
                .cmp(&b.scenario)
                .then(a.idle_s.total_cmp(&b.idle_s))
        });
        ResponseBody::Sessions(v)
    }
}

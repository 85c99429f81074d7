//! `Close`: a session ends.

use crate::fair::ClientId;
use crate::reply::unknown_session;
use crate::server::Sessions;
use excavator_protocol::{ResponseBody, SessionId};

impl Sessions {
    pub(crate) fn on_close(&self, client: &ClientId, id: SessionId) -> ResponseBody {
        if self.table.remove(&id, client) {
            ResponseBody::Closed
        } else {
            ResponseBody::Error(unknown_session())
        }
    }
}

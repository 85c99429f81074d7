//! `Close`: a session ends.

use crate::reply::unknown_session;
use crate::server::Sessions;
use excavator_protocol::{ResponseBody, SessionId};

impl Sessions {
    pub(crate) fn on_close(&self, id: SessionId) -> ResponseBody {
        if self.table.remove(&id) {
            ResponseBody::Closed
        } else {
            ResponseBody::Error(unknown_session())
        }
    }
}

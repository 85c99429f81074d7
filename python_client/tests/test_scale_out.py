"""Scale-out: a router and two client-mode servers on one host, an ExcavatorVectorEnv over
both; one server dies: a typed error naming it within the timeout, the other server's
sessions keep stepping. And no session leaks when a vector env's creates partly fail."""

from __future__ import annotations

import subprocess
import tempfile
import time
import uuid

import numpy as np
import pytest

from excavator_gym import ExcavatorVectorEnv, RequestTimeout
from excavator_gym import errors as E
from excavator_gym.transport.client import Connection
from excavator_gym.tools.local_server import free_port

from conftest import ServerProcess, excavator_bin


class Proc:
    """A child process with its log in a temporary file."""

    def __init__(self, *args: str):
        self.log = tempfile.TemporaryFile()
        self.p = subprocess.Popen([str(excavator_bin()), *args], stdout=subprocess.DEVNULL, stderr=self.log)

    def kill(self):
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()

    def stop(self):
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(10)
            except subprocess.TimeoutExpired:
                self.kill()
        self.log.close()


@pytest.fixture
def router_and_two_servers():
    router = f"tcp/127.0.0.1:{free_port()}"
    tag = uuid.uuid4().hex[:6]
    procs = [Proc("router", "--listen", router)]
    time.sleep(0.3)
    ids = [f"a-{tag}", f"b-{tag}"]
    # Client mode, no --listen: the two servers share the host without a port each.
    servers = {sid: Proc("serve", "--mode", "client", "--connect", router, "--server-id", sid) for sid in ids}
    procs += servers.values()
    conn = Connection(router, timeout=10.0)
    try:
        for sid in ids:
            conn.server(sid)  # waits until it answers
    finally:
        conn.close()
    yield router, ids, servers
    for p in procs:
        p.stop()


def test_a_dead_server_is_a_typed_error_and_the_others_keep_stepping(router_and_two_servers):
    router, (a, b), servers = router_and_two_servers
    timeout = 2.0
    venv = ExcavatorVectorEnv(4, endpoint=router, server_id=[a, b], mode="direct", scenario="free-0", timeout=timeout)
    venv.reset(seed=0)
    zero = np.zeros((4, 3), np.float32)
    for _ in range(10):
        venv.step(zero)
    servers[b].kill()
    # The requests sent to b, counted (no wall-clock race on a loaded machine).
    to_b = []
    handle_b = next(s for s in venv.servers if s.server_id == b)
    plain_send = handle_b.send
    handle_b.send = lambda payload, timeout=None, handler=None: (to_b.append(timeout), plain_send(payload, timeout, handler))[1]
    t0 = time.monotonic()
    with pytest.raises(RequestTimeout) as e:
        venv.step(zero)
    took = time.monotonic() - t0
    assert e.value.server_id == b and b in str(e.value)
    # Within the timeout by construction: the try and its retry, each given half of it.
    assert to_b == [timeout / 2, timeout / 2], to_b
    assert took < timeout + 5.0, f"the error came within about the {timeout} s timeout ({took:.2f} s)"
    # Sub-environments 0 and 2 live on a, 1 and 3 on b (round-robin).
    before = venv._obs.copy()
    for k in range(20):
        obs, rew, term, trunc, info = venv.step(np.full((4, 3), 0.3, np.float32))
        assert not np.array_equal(obs[[0, 2]], before[[0, 2]]), "a's sessions step"
        before = obs
        assert info["server_unavailable"].tolist() == [False, True, False, True]
        assert trunc[1] and trunc[3] and rew[1] == 0 and rew[3] == 0
    assert len(to_b) == 2, "the dead server is skipped, not asked again at every step"
    # a's sessions are consistent with the client: their sequence numbers agree.
    seqs = sorted(s["seq"] for s in venv.servers[0].list_sessions())
    assert seqs == sorted(int(venv._engine.seq[i]) for i in (0, 2)) == [10 + 1 + 20] * 2
    # reset() tries b again and says it is still down.
    with pytest.raises(RequestTimeout):
        venv.reset(seed=1)
    venv.close()


def test_a_partial_create_failure_leaks_no_session():
    srv = ServerProcess(extra=["--max-sessions", "3"]).start()
    try:
        venv = ExcavatorVectorEnv(5, endpoint=srv.endpoint, server_id=srv.server_id, mode="direct")
        with pytest.raises(E.ServerFull):
            venv.reset(seed=0)
        venv.close()
        # The creates that succeeded were closed: the server has room for 3 again.
        full = ExcavatorVectorEnv(3, endpoint=srv.endpoint, server_id=srv.server_id, mode="direct")
        try:
            full.reset(seed=0)
        finally:
            full.close()
    finally:
        srv.stop()

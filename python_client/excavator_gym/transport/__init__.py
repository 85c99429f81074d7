"""How the client reaches a server: the wire format of ``protocol/WIRE.md``
(:mod:`~excavator_gym.transport.wire`, the schema and its generic codec), the hand-packed
fast paths of the hot requests (:mod:`~excavator_gym.transport.fast`, variant indices and
layouts taken from the schema), the zenoh configuration
(:mod:`~excavator_gym.transport.config`), the request/reply client that sends each request
once (:mod:`~excavator_gym.transport.client`), the engine that owns an environment's
sessions, sequence numbers, retries and batches in flight, the one exactly-once path of
the single and the vector env (:mod:`~excavator_gym.transport.engine`), and zenoh from a
forked process (:mod:`~excavator_gym.transport.proxy`).

Import order, one way only: ``wire`` <- ``fast`` <- ``client`` <- ``engine``; ``config``
<- ``proxy`` <- ``client``. Nothing here imports the environments.
"""

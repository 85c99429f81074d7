"""How the client reaches a server: the wire format of ``protocol/WIRE.md``
(:mod:`~excavator_gym.transport.wire`, the schema and its generic codec), the hand-packed
fast paths of the hot requests (:mod:`~excavator_gym.transport.fast`, variant indices and
layouts taken from the schema), the zenoh configuration
(:mod:`~excavator_gym.transport.config`), the request/reply client with its exactly-once
sequence numbers (:mod:`~excavator_gym.transport.client`) and zenoh from a forked process
(:mod:`~excavator_gym.transport.proxy`).

Import order, one way only: ``wire`` <- ``fast`` <- ``client``; ``config`` <- ``proxy``
<- ``client``. Nothing here imports the environments.
"""

"""Tools around the client: the client throughput benchmark
(:mod:`~excavator_gym.tools.bench`, ``excavator-bench``), an ``excavator serve`` process on
a free port for demos and tests (:mod:`~excavator_gym.tools.local_server`) and the
connection arguments the commands share (:mod:`~excavator_gym.tools.cli`)."""

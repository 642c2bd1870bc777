"""The baseline zoo: agent names (``agents``), the paper's policy towers (``networks``), PPO with the
bf16 fast path (``ppo``, precision in ``midbench.precision``), training runs (``train``), their
envs (``vec``), sweeps (``sweep``), trained runs as agents (``zoo_agent``) and training speed
(``bench``)."""

"""A tuning config small enough for tests: four steps of four scenarios over 0.3 s."""

from jaxsmc.tuner.config import default_config, validate


def tiny(**over) -> dict:
    """The packaged default shrunk (``over``: section -> fields to change), validated."""
    tc = default_config().to_dict()
    tc["optim"].update(steps=4, val_every=2, checkpoint_every=2, horizons=[[0, 0.3]], warmup=1)
    tc["scenarios"].update(batch=4, val=4, test=4)
    tc["eval"]["T"] = 0.5
    tc["cost"]["chatter_from"] = 0.05  # below the tiny horizons (the estimate stays exercised)
    tc["baseline"].update(popsize=4, batch=2)
    for sec, d in over.items():
        tc[sec].update(d)
    return validate(tc)


ES_MINMAX = {
    "mode": "minmax",
    "method": "cmaes",
    "pool": 2,
    "every": 1,
    "attack_steps": 1,
    "attack_starts": 2,
    "popsize": 3,
    "attack_cost": "itae",
}
"""A ``[robust]`` section for the CMA-ES min-max search at a tiny size."""

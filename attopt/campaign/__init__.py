"""Monte Carlo campaigns: dispersions of a nominal file, reproducible seeds, runs on local
processes or a ``dask.distributed`` cluster, results with statistics and requirement checks.

Layer 8: it drives the layers below through their public entry points (slew solver, estimation
scenarios, closed-loop simulation) and knows nothing of how a run works inside. Importing it
needs neither dask nor pandas (the runner and the table import them when used).

>>> from attopt.campaign import load_campaign, execute            # doctest: +SKIP
>>> result = execute(load_campaign("problems/campaign_b1b_inertia.yaml"), "out/mc", runs=50)
>>> result.save("out/mc")["requirements"]
"""
from attopt.campaign.engine import RunRecord, RunStatus, execute, reproduce, run_one
from attopt.campaign.results import CampaignResult
from attopt.campaign.spec import (Campaign, Draw, campaign_from_dict, load_campaign,
                                  scenario_of_run)

__all__ = ["Campaign", "Draw", "load_campaign", "campaign_from_dict", "execute", "run_one",
           "reproduce", "scenario_of_run", "RunRecord", "RunStatus", "CampaignResult"]

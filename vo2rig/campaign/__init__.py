"""Campaigns: Monte Carlo robustness of controllers over a plant family.

- `vo2rig.plant.family`: plant families (distributions over the simulated rig's parameters)
  and their reproducible draws;
- `vo2rig.campaign.spec`: campaign files (draws x noise seeds x experiments x controllers);
- `vo2rig.campaign.points`: what a worker computes (a draw's calibration, one point);
- `vo2rig.campaign.runner`: local worker processes or a Dask cluster, resumable;
- `vo2rig.campaign.summary`, `figures`: the table, the per-controller summary, the figures.

Programmatic use (e.g. tuning on `design` draws)::

    from vo2rig.campaign.spec import load_campaign
    from vo2rig.campaign.runner import run_campaign
    campaign = load_campaign("config/campaigns/robustness-smoke.yaml")
    stats = run_campaign(campaign, Path("out/c1"), workers=2)
    summary = json.loads((stats.out / "summary.json").read_text())
"""

"""Monte-Carlo campaigns on Dask: campaign files, runs on workers, the results table.

Kept import-free: a Dask worker imports ``quadftc_ros.campaign.worker`` only, and sets up
its environment before the cores are imported (docs/campaigns.md).
"""

"""``pipeline export``: the warehouse as an imitation-learning dataset (docs/export.md).

    plan.py      episodes (extract's living segments), their pickup tasks, the data files
    steps.py     one data file's steps: states, actions, waypoints, situations, view angles
    stats.py     per-feature moments merged file by file (meta/stats.json)
    lerobot.py   the LeRobot v3.0 files: info.json, data and episode files, tasks, stats
    lerobot_writer.py  writes them a data file at a time
    flat.py      --format episodes: episodes.parquet, steps.parquet, tasks.parquet
    run.py       reads the fresh versions, writes into a hidden folder, renames it last
"""

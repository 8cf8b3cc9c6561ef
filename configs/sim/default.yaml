# §4.1: 60 s episodes at 0.01 s; MJX solver settings (see benchmarks/NOTES.md): all at the
# defaults of mjxevo/config.py's SimConfig, where each setting is explained.

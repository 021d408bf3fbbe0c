# decoup configuration. Every key is typed by decoup/config.py (unknown keys and wrong types fail).
# Override on the command line: `decoup config show cabinets.split=test preset=smoke`.
defaults:
  - schema
  - cabinets: procedural
  - robot: mobile_panda
  - sim: cpu
  - preset: quick   # smoke (seconds, tests) | quick (the embedded default main job) | paper (the paper's budgets)
  - experiment: default   # what `decoup pipeline` runs: default | table_i | table_ii | fig5 | robots (conf/experiment/)
  - _self_

# The embedded default: procedural cabinets from the committed catalog decoup/data/cabinets/default.json (15 train, 12 val,
# 10 test); catalog=generated builds a family of n cabinets from family_seed. Keys and defaults: the cabinets
# section of decoup/config.py.
source: procedural

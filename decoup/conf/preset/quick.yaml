# @package _global_
# The embedded default main job and the project's recipe (not the paper's: see preset=paper): oracle
# demonstrations, relative features and LayerNorm critics let SAC learn within a CPU budget. Its values are the
# defaults of decoup/config.py; the other presets change some of them.
preset_name: quick

# PartNet-Mobility cabinets, for users who have ManiSkill's partnet_mobility files.
# root must hold dataset/<id>/mobility*.urdf; the 25 ids come from ManiSkill's info_cabinet_drawer_train.json.
source: partnet
root: null

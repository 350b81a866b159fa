# Navigation only: the three simulated GNM-style robots in the indoor training family, equal
# weights. Record the data first (docs/eval.md, "The navigation suite per robot"):
#   xembody sim record --embodiment {locobot,jackal,go1} --task indoor --episodes 800 \
#     --runs-per-route 4 --excursions 0.2 --image-size 64 --workers 2 --out data
data_root: ../../data
datasets:
  - {spec: sim_locobot, name: sim_locobot_indoor, path: sim_locobot_indoor, weight: 1.0}
  - {spec: sim_jackal, name: sim_jackal_indoor, path: sim_jackal_indoor, weight: 1.0}
  - {spec: sim_go1, name: sim_go1_indoor, path: sim_go1_indoor, weight: 1.0}

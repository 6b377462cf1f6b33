# scenes.sh, sourced by run.sh here and by docs/edit/make.sh: the three scenes' photo, mask and
# hints (the bundled example; two photos of ../shared/data/photos with the masks and hints kept
# here), given `ex` (examples/), `ph` (the shared photos) and `seam` (this folder).
declare -A IMG=([cher]=$ex/chenonceau.jpg [sea]=$ph/sea_waves_narwhals.jpg [lake]=$ph/lake_rowboats_gravel_shore_sunset.jpg)
declare -A MASK=([cher]=$ex/chenonceau_mask.png [sea]=$seam/sea_mask.png [lake]=$seam/lake_mask.png)
declare -A HINTS=([cher]=$ex/chenonceau_hints.json [sea]=$seam/sea_hints.json [lake]=$seam/lake_hints.json)

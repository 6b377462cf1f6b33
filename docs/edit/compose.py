"""compose.py OUT.jpg T A B [C ...]: frame T of each loop (a folder of PNG frames, as
`slr animate --format png` writes), side by side, each scaled to 400 px wide, 6 px white gaps."""
import sys
from PIL import Image

out, t, loops = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
tiles = []
for d in loops:
    im = Image.open(f"{d}/{t:06d}.png").convert("RGB")
    w, h = im.size
    tiles.append(im.resize((400, round(400 * h / w)), Image.LANCZOS))
gap = 6
width = sum(tile.width for tile in tiles) + gap * (len(tiles) - 1)
canvas = Image.new("RGB", (width, tiles[0].height), "white")
x = 0
for tile in tiles:
    canvas.paste(tile, (x, 0))
    x += tile.width + gap
canvas.save(out, quality=88)

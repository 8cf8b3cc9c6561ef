"""Renders an HTML page in headless Chromium and checks that it shows: every image, no blank.

    python benchmarks/check_page.py PAGE.html [--out DIR] [--width 1200]

1. Chromium loads a probe copy of the page (written to a temporary folder, with a
   <base href> to the page's folder so its relative links resolve as they do for the page),
   a script appended that writes into the DOM each <img>'s load state and box, each
   <section>'s box and the page's height; `--dump-dom` returns them. The page itself needs
   no JavaScript: only the probe runs any.
2. Chromium screenshots the page itself, at the full height: DIR/page.png; each <section> is
   cropped from it into DIR/section-<id>.png (one screenshot per section of the report).
3. Checks: each <img> loaded and decoded in Chromium (naturalWidth > 0), its file decodes
   here too (PIL), its box in the screenshot is not blank, and the screenshot is not blank.

Prints the screenshots' paths and 'ok', or one line per problem and exits 1. Used by
tests/test_study_report.py (skipped where no Chromium is installed) and by hand.
"""

from __future__ import annotations

import argparse
import html
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple
from urllib.parse import unquote, urlparse

CHROMIUMS = ('chromium', 'chromium-browser', 'google-chrome', 'chrome')
MAX_HEIGHT = 30000  # px; a taller page is cut (and says so)
TIMEOUT_S = 120
PROBE_ID = 'mjxevo-probe'
PROBE = (
  """<script>
window.addEventListener('load', () => {
  const box = e => { const b = e.getBoundingClientRect();
    return [b.left + scrollX, b.top + scrollY, b.width, b.height].map(Math.round); };
  const out = {height: document.documentElement.scrollHeight,
    images: [...document.images].map(i => ({src: i.getAttribute('src'),
      loaded: i.complete && i.naturalWidth > 0, width: i.naturalWidth, box: box(i)})),
    sections: [...document.querySelectorAll('section')].map(s => ({id: s.id, box: box(s)}))};
  const pre = document.createElement('pre');
  pre.id = '%s';
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""
  % PROBE_ID
)


class PageCheck(NamedTuple):
  ok: bool
  problems: list  # one line each
  screenshot: Path
  sections: list  # (id, path of its crop)
  images: int  # <img> elements found


def find_chromium() -> str | None:
  for name in CHROMIUMS:
    path = shutil.which(name)
    if path:
      return path
  return None


def _chromium(exe: str, args: list[str], profile: Path) -> subprocess.CompletedProcess:
  cmd = [
    exe,
    '--headless',
    '--no-sandbox',
    '--disable-gpu',
    '--disable-background-networking',
    '--disable-component-update',
    '--no-first-run',
    '--disable-dev-shm-usage',
    '--hide-scrollbars',
    '--force-device-scale-factor=1',
    f'--user-data-dir={profile}',
    *args,
  ]
  return subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S)


def probe(exe: str, page: Path, width: int, tmp: Path) -> dict:
  """What Chromium sees in the page: {'height', 'images': [...], 'sections': [...]}."""
  text = page.read_text(encoding='utf-8')
  base = f'<base href="{page.parent.resolve().as_uri()}/">'
  text = re.sub(r'(<head[^>]*>)', lambda m: m.group(1) + base, text, count=1, flags=re.I)
  text = re.sub(r'</body>', lambda m: PROBE + m.group(0), text, count=1, flags=re.I)
  probe_page = tmp / 'probe.html'
  probe_page.write_text(text, encoding='utf-8')
  res = _chromium(
    exe,
    [
      f'--window-size={width},900',
      '--virtual-time-budget=10000',
      '--dump-dom',
      probe_page.as_uri(),
    ],
    tmp / 'profile-probe',
  )
  m = re.search(rf'<pre id="{PROBE_ID}">(.*?)</pre>', res.stdout, re.S)
  if not m:
    raise RuntimeError(
      f'chromium did not run the probe (exit {res.returncode}): '
      + ' '.join(res.stderr.split())[-300:]
    )
  return json.loads(html.unescape(m.group(1)))


def _blank(img) -> bool:
  """Nearly one colour: a region where nothing rendered."""
  import numpy as np

  a = np.asarray(img.convert('L'), float)
  return a.size == 0 or float(a.std()) < 2.0


def _local(src: str, folder: Path) -> Path | None:
  url = urlparse(src)
  if url.scheme in ('', 'file'):
    return (folder / unquote(url.path)).resolve() if not url.scheme else Path(unquote(url.path))
  return None  # data: URIs and the like are checked by Chromium only


def check_page(page: Path, out: Path, width: int = 1200) -> PageCheck:
  """Screenshots of `page` into `out`, and the problems found (the checks above, 1-3)."""
  from PIL import Image

  page, out = Path(page).resolve(), Path(out)
  exe = find_chromium()
  if exe is None:
    raise RuntimeError('no chromium on PATH (apt-get install chromium)')
  out.mkdir(parents=True, exist_ok=True)
  problems = []
  with tempfile.TemporaryDirectory() as tmp:
    tmp = Path(tmp)
    seen = probe(exe, page, width, tmp)
    height = int(seen['height'])
    if height > MAX_HEIGHT:
      problems.append(f'page is {height} px tall; screenshot cut at {MAX_HEIGHT} px')
      height = MAX_HEIGHT
    shot = out / 'page.png'
    shot.unlink(missing_ok=True)
    res = _chromium(
      exe,
      [
        f'--window-size={width},{height}',
        '--virtual-time-budget=10000',
        f'--screenshot={shot}',
        page.as_uri(),
      ],
      tmp / 'profile-shot',
    )
    if not shot.is_file():
      raise RuntimeError(
        f'chromium wrote no screenshot (exit {res.returncode}): '
        + ' '.join(res.stderr.split())[-300:]
      )
  image = Image.open(shot).convert('RGB')
  if _blank(image):
    problems.append(f'{shot}: the screenshot is blank')
  for im in seen['images']:
    src = im['src']
    if not im['loaded']:
      problems.append(f'<img src="{src}">: chromium could not load or decode it')
    path = _local(src, page.parent)
    if path is not None:
      try:
        with Image.open(path) as f:
          f.load()
      except Exception as e:  # missing, truncated or not an image
        problems.append(f'<img src="{src}">: {type(e).__name__}: {e}')
    x, y, w, h = im['box']
    if w < 2 or h < 2 or _blank(image.crop((x, y, x + w, y + h))):
      problems.append(f'<img src="{src}">: blank where it is drawn ({w}x{h} at {x},{y})')
  sections = []
  for s in seen['sections']:
    x, y, w, h = s['box']
    crop = image.crop((0, max(0, y - 8), image.width, min(image.height, y + h + 8)))
    path = out / f'section-{s["id"] or len(sections)}.png'
    crop.save(path)
    sections.append((s['id'], path))
    if h < 2 or _blank(crop):
      problems.append(f'section {s["id"]!r}: blank')
  return PageCheck(not problems, problems, shot, sections, len(seen['images']))


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
  p.add_argument('page', type=Path)
  p.add_argument('--out', type=Path, default=None, help="default: PAGE's folder/screenshots")
  p.add_argument('--width', type=int, default=1200)
  args = p.parse_args(argv)
  if not args.page.is_file():
    print(f'check_page: error: {args.page}: no such page', file=sys.stderr)
    return 2
  try:
    result = check_page(args.page, args.out or args.page.parent / 'screenshots', args.width)
  except (RuntimeError, subprocess.TimeoutExpired) as e:
    print(f'check_page: error: {e}', file=sys.stderr)
    return 2
  print(result.screenshot)
  for _, path in result.sections:
    print(path)
  for line in result.problems:
    print(f'check_page: {line}', file=sys.stderr)
  print(
    f'{result.images} images, {len(result.sections)} sections: '
    + ('ok' if result.ok else f'{len(result.problems)} problems')
  )
  return 0 if result.ok else 1


if __name__ == '__main__':
  sys.exit(main())

"""Times the operator's page in headless Chromium from inside (docs/page.md, "Measured"):
each map update (fetch of the changed slices and repaint), each state drawing, a whole-map
fetch. Not a test: run it against a live process with a page, e.g. the twin on a 100 m design:

  sed -e "s/^length_m = 30/length_m = 100/" -e "s/^cell_m = 0.10/cell_m = 0.05/" STATE/twin-design.toml > long.toml
  cutmap-live --twin --twin-scans 8 --twin-period 4 --design long.toml --machine STATE/twin-machine.toml \
      --state s --config live.toml --http 127.0.0.1:48080 --users users.toml &
  PYTHONPATH=target/py-page python3 crates/bench/py/page_measure.py http://127.0.0.1:48080 USER PASSWORD
"""

import json
import sys
import time

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
base, user, password = sys.argv[1], sys.argv[2], sys.argv[3]
o = webdriver.ChromeOptions()
for a in ["--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1600,1000"]:
    o.add_argument(a)
o.binary_location = "/usr/bin/chromium"
d = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=o)
# Time every map fetch+paint and every state update, from inside the page.
d.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": """
window.__t = {fetch: [], show: [], bytes: []};
const of = window.fetch;
window.fetch = async (...a) => { const r = await of(...a); if (String(a[0]).includes('/api/map')) { const c = r.clone(); c.arrayBuffer().then(b => window.__t.bytes.push(b.byteLength)); } return r; };
"""})
t0 = time.time()
d.get(base)
d.find_element(By.ID, "login-user").send_keys(user)
d.find_element(By.ID, "login-password").send_keys(password)
d.find_element(By.ID, "login-form").submit()
time.sleep(2)
d.execute_script("""
for (const n of ['fetchMap', 'show']) {
  const f = window[n];
  window[n] = function(...a) { const s = performance.now(); const r = f.apply(this, a);
    if (r && r.then) { return r.then(v => { window.__t[n === 'fetchMap' ? 'fetch' : 'show'].push(performance.now() - s); return v; }); }
    window.__t[n === 'fetchMap' ? 'fetch' : 'show'].push(performance.now() - s); return r; };
}
""")
# A full reload of the map (since=0) timed: what a new page costs.
full = d.execute_async_script("""
const done = arguments[0]; const s = performance.now();
fetch('/api/map?since=0').then(r => r.arrayBuffer()).then(b => done([performance.now() - s, b.byteLength]));
""")
time.sleep(20)
t = d.execute_script("return window.__t")
geo = d.execute_script("return [geo.slices, geo.u_bins]")
logs = [l for l in d.get_log("browser") if l["level"] in ("SEVERE", "WARNING")]
d.save_screenshot("target/page-measure.png")
print(json.dumps({"slices_ubins": geo, "full_map_fetch_ms_bytes": full, "fetch_ms": t["fetch"], "show_ms": t["show"], "map_bytes": t["bytes"], "console": logs}))
d.quit()

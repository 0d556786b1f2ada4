#!/usr/bin/env python3
"""The operator's page in headless Chromium (Debian's chromium and chromium-driver,
driven by Selenium): log in, watch the twin's scans arrive, click a chainage, approve the
plan as operator, see a viewer refused; no console message; a screenshot.

Usage: page_browser.py BASE_URL SCANS OPERATOR:PASSWORD VIEWER:PASSWORD SCREENSHOT.png
Prints a JSON summary on success; exits 1 with the reason on the first failure.
"""
import json
import sys
import time

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By

base, scans, op, viewer, shot = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]


def fail(msg):
    print("page_browser: FAIL: " + msg, file=sys.stderr)
    try:
        d.save_screenshot(shot)
        print(d.find_element(By.TAG_NAME, "body").text[:3000], file=sys.stderr)
        print(d.get_log("browser"), file=sys.stderr)
    except Exception:
        pass
    sys.exit(1)


def wait(what, cond, timeout=120):
    end = time.time() + timeout
    while time.time() < end:
        try:
            v = cond()
            if v:
                return v
        except Exception:
            pass
        time.sleep(0.1)
    fail(f"timed out waiting for {what}")


opts = webdriver.ChromeOptions()
opts.binary_location = "/usr/bin/chromium"
for a in ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
          "--window-size=1400,2200", "--disable-background-networking",
          "--disable-component-update", "--no-first-run"]:
    opts.add_argument(a)
opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
d = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
summary = {}
try:
    t = lambda i: d.find_element(By.ID, i).text

    def log_in(who):
        user, password = who.split(":", 1)
        d.get(base + "/")
        wait("the login form", lambda: d.find_element(By.ID, "login-box").is_displayed())
        d.find_element(By.ID, "login-user").send_keys(user)
        d.find_element(By.ID, "login-password").send_keys(password)
        d.find_element(By.ID, "login-button").click()
        wait("the live view", lambda: d.find_element(By.ID, "main").is_displayed())
        wait("the first state", lambda: t("last-outcome") not in ("", "—"))

    # A viewer: sees the scans, cannot approve.
    log_in(viewer)
    if not t("who").endswith("(viewer)"):
        fail(f"who: {t('who')!r}")
    wait("a plan as the viewer sees it", lambda: t("plan-id").startswith("#"))
    if d.find_element(By.ID, "approve").is_enabled():
        fail("the approve button is enabled for a viewer")
    d.find_element(By.ID, "logout").click()
    wait("the login form after logout", lambda: d.find_element(By.ID, "login-box").is_displayed())

    # The operator: the under count changes as the scans arrive.
    log_in(op)
    seen = []

    def all_scans():
        v = t("under-cells")
        if v not in seen:
            seen.append(v)
        # mapped / rejected / refused / skipped: every scan handled.
        return sum(int(x) for x in t("counters").split(" / ")[:3]) == scans

    wait(f"{scans} scans handled", all_scans, timeout=300)
    summary["under_counts_seen"] = seen
    if len(seen) < 2 or not any(v.isdigit() and int(v) > 0 for v in seen):
        fail(f"the under count did not change with the scans: {seen}")

    # Click a chainage: the section there.
    geo = d.execute_script("return [geo.slices, geo.slice_m];")
    st = d.execute_script("return state;")
    ch = st["last_scan"]["chainage_m"] - 2.0  # behind the machine: cut and scanned
    ov = d.find_element(By.ID, "overlay")
    w = ov.size["width"]
    x = (ch / (geo[0] * geo[1])) * w - w / 2
    ActionChains(d).move_to_element_with_offset(ov, int(round(x)), 0).click().perform()
    wait("the section", lambda: t("section-chainage").endswith(" m"))
    got = float(t("section-chainage").split()[0])
    px = geo[0] * geo[1] / w  # metres per pixel on the page
    if abs(got - ch) > px + geo[1]:
        fail(f"clicked at chainage {ch:.2f} m, the section is at {got:.2f} m")
    seen_cols = int(t("section-seen").split()[0])
    summary["section"] = {"clicked_m": round(ch, 2), "shown_m": got, "columns_seen": seen_cols,
                          "under": t("section-under")}
    if seen_cols == 0:
        fail("the section near the machine shows no column")

    # Approve the plan.
    wait("a plan to approve", lambda: t("plan-phase") == "planned"
         and d.find_element(By.ID, "approve").is_enabled())
    plan_id = t("plan-id")
    d.find_element(By.ID, "approve").click()
    wait("the approval", lambda: t("plan-phase") == "approved")
    summary["approved"] = {"plan": plan_id, "message": t("message"), "note": t("plan-summary")}
    if "approved" not in t("message"):
        fail(f"message after approving: {t('message')!r}")
    rows = d.find_elements(By.CSS_SELECTOR, "#setpoints tbody tr")
    summary["setpoint_rows"] = len(rows)
    if not rows:
        fail("no setpoint in the table")

    d.save_screenshot(shot)
    logs = d.get_log("browser")
    if logs:
        fail(f"console messages: {logs}")
    print(json.dumps(summary))
finally:
    d.quit()

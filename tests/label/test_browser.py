"""The workbench in a real browser (Debian's headless Chromium driven by Playwright), end to end.

An unlabelled generated episode (48 frame numbers, number 20 dropped) is labelled with
the mouse, the keyboard and the autocomplete; a planted misspelling shows a live finding
whose fix applies with one click; the save lands as a new revision that `rsdata validate`
passes. A second browser context saving against the stale revision is refused and loses
nothing. Screenshots of each step go to docs/img/ for docs/label.md.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rsdata.converters.joint_attach import attach_joints
from rsdata.dataset import Dataset
from rsdata.dataset.segments import segments_of
from rsdata.samples.wam_log import write_wam_json
from tests.label.conftest import VIDEO

# The screenshots of docs/label.md: `RSDATA_SCREENSHOTS=docs/img pytest tests/label` writes them there (a plain run
# keeps them in a temporary folder, so the tests leave the checkout as it was).
SHOTS = os.environ.get("RSDATA_SCREENSHOTS")
VIEWPORT = {"width": 1400, "height": 1050}


def until(page: Any, expression: str, arg: Any = None, timeout: float = 15.0) -> None:
    """Poll ``expression`` (a JS function of ``arg``) until it is truthy; the page's CSP forbids wait_for_function's eval."""
    deadline = time.monotonic() + timeout
    while not page.evaluate(expression, arg):
        if time.monotonic() >= deadline:  # what the page showed, so a failure in CI can be read
            seen = page.evaluate("() => [document.querySelector('#status')?.textContent, "
                                 "document.querySelector('#findings')?.innerText, "
                                 "document.querySelector('#sel-text')?.value]")
            raise AssertionError(f"timed out waiting for {expression}; status, findings, label box: {seen}; "
                                 f"page errors: {getattr(page, 'errors', None)}")
        time.sleep(0.05)


def shot(page: Any, name: str) -> None:
    folder = Path(SHOTS) if SHOTS else Path(tempfile.gettempdir()) / "rsdata-label-screenshots"
    folder.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(folder / name), full_page=True)


def open_episode(browser: Any, url: str) -> Any:
    page = browser.new_context(viewport=VIEWPORT).new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.errors = errors
    page.goto(url)
    page.wait_for_selector("#episodes tbody tr")
    return page


def enter_episode(page: Any) -> None:
    page.click(f'#episodes tbody tr[data-id="{VIDEO}"]')
    page.wait_for_selector("#episode-view:not([hidden])")
    until(page, "() => document.querySelector('#color').complete && document.querySelector('#color').naturalWidth > 0")


def command_track(page: Any) -> Any:
    return page.locator('.track[data-type="command"]:not(.proposed)')


def drag_on_track(page: Any, first_index: int, last_index: int, frames: int = 47) -> None:
    """Drag on the command track from the middle of storage frame ``first_index`` to that of ``last_index``."""
    box = command_track(page).bounding_box()
    x = lambda i: box["x"] + (i + 0.5) / frames * box["width"]  # noqa: E731
    y = box["y"] + box["height"] / 2
    page.mouse.move(x(first_index), y)
    page.mouse.down()
    page.mouse.move(x((first_index + last_index) / 2), y, steps=4)
    page.mouse.move(x(last_index), y, steps=4)
    page.mouse.up()


def type_with_completion(page: Any, typed: list[str], finish: str = "") -> None:
    """Type each piece into the label box and take the first completion offered with Tab; then ``finish``."""
    text = page.locator("#sel-text")
    for piece in typed:
        before = text.input_value()
        page.keyboard.type(piece)
        # the list offered for this piece, not one still showing from the piece before (the answer is async)
        until(page, "(p) => { const li = document.querySelector('#complete:not([hidden]) li.active'); "
              "return li !== null && li.textContent.startsWith(p); }", piece)
        page.keyboard.press("Tab")
        until(page, "(b) => document.querySelector('#sel-text').value !== b && "
              "document.querySelector('#sel-text').value.endsWith(' ')", before + piece)
    page.keyboard.type(finish)


def test_label_an_unlabelled_episode_end_to_end(browser: Any, dataset: Path, serve: Any) -> None:
    running = serve(dataset, annotator="alice")
    page = open_episode(browser, running.page_url())
    assert page.locator("#episodes tbody tr").count() == 1
    assert "0%" in page.locator(f'#episodes tbody tr[data-id="{VIDEO}"]').inner_text()
    shot(page, "label-episodes.png")
    enter_episode(page)
    assert page.text_content("#frame-count") == "47"

    # scrub: keyboard (→, Shift+→ ten) and the slider; the frame after the dropped one is marked
    page.keyboard.press("ArrowRight")
    page.keyboard.press("Shift+ArrowRight")
    assert page.text_content("#frame-index") == "11" and page.text_content("#frame-number") == "11"
    assert float(page.text_content("#frame-time")) == 11 * 1000 / 30 or abs(float(page.text_content("#frame-time")) - 366.7) < 0.2
    page.locator("#scrub").fill("20")
    assert page.text_content("#frame-number") == "21"  # number 20 was dropped: storage index 20 is frame 21
    assert page.locator("#frame-gap").is_visible() and "1 frame(s) dropped" in page.text_content("#frame-gap")
    page.keyboard.press("End")
    assert page.text_content("#frame-index") == "46" and page.text_content("#frame-number") == "47"
    page.keyboard.press("Home")
    assert page.text_content("#frame-index") == "0"

    # a segment with the mouse: storage frames 0..23 = frame numbers 0..24
    drag_on_track(page, 0, 23)
    assert page.input_value("#sel-start") == "0" and page.input_value("#sel-end") == "24"
    # the command through the autocomplete, with a planted misspelling of the object
    type_with_completion(page, ["w", "gr"], finish="plastic_botle")
    page.keyboard.press("Escape")
    finding = page.locator("#findings li.error", has_text="plastic_botle")
    finding.wait_for()
    assert "did you mean `plastic_bottle`?" in finding.inner_text()
    assert page.locator(".seg.has-error").count() == 1
    shot(page, "label-finding.png")
    # dispatched on the button itself: a findings list re-rendered under a pointer click cannot move it elsewhere
    finding.locator("button.fix").dispatch_event("click")
    until(page, "() => !document.querySelector('#findings li.error')")
    assert command_track(page).locator(".seg").first.inner_text() == "wam grasp plastic_bottle"

    # the rest with the keyboard: playhead to storage frame 24, N makes a segment there (to the end: 30 frames asked)
    page.locator("#timeline").focus()
    for key in ["Shift+ArrowRight", "Shift+ArrowRight"] + ["ArrowRight"] * 4:
        page.keyboard.press(key)
    assert page.text_content("#frame-number") == "25"
    page.keyboard.press("n")
    assert page.input_value("#sel-start") == "25" and page.input_value("#sel-end") == "47"
    type_with_completion(page, ["w", "h", "pla"])
    page.keyboard.press("Enter")
    until(page, "() => !!document.querySelector('#findings li.clean')")
    shot(page, "label-workbench.png")

    page.click("#save")
    until(page, "() => document.querySelector('#status').textContent.startsWith('saved revision 2')")
    assert "revision 2 · alice" in page.text_content("#history")
    assert page.errors == []

    done = subprocess.run([sys.executable, "-m", "rsdata", "validate", str(dataset), "--json"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert json.loads(done.stdout)["findings"] == []
    ep = Dataset(dataset).episode(VIDEO)
    stored = [(s.type, s.start, s.end, s.text, s.provenance, s.annotator) for s in segments_of(ep)]
    assert stored == [("command", 0, 24, "wam grasp plastic_bottle", "annotated", "alice"),
                      ("command", 25, 47, "wam hold plastic_bottle", "annotated", "alice")]
    assert ep.entry.revision == 2 and ep.entry.options["label_history"][-1]["annotator"] == "alice"


def test_a_save_against_a_stale_revision_is_refused_and_nothing_is_lost(browser: Any, dataset: Path, serve: Any) -> None:
    running = serve(dataset, annotator="bob")
    first, second = open_episode(browser, running.page_url()), open_episode(browser, running.page_url())
    enter_episode(first)
    enter_episode(second)
    drag_on_track(first, 0, 9)
    first.keyboard.type("wam grasp plastic_bottle")
    first.keyboard.press("Escape")
    first.click("#save")
    until(first, "() => document.querySelector('#status').textContent.startsWith('saved revision 2')")

    drag_on_track(second, 30, 40)
    second.keyboard.type("wam hold glass_cup")
    second.keyboard.press("Escape")
    second.click("#save")
    second.wait_for_selector("#stale:not([hidden])")
    assert "revision 1" in second.text_content("#stale-text") and "revision 2" in second.text_content("#stale-text")
    shot(second, "label-stale.png")
    # the refused draft is still in the page, and the stored labels are exactly the first save's
    assert command_track(second).locator(".seg").inner_text() == "wam hold glass_cup"
    stored = [(s.start, s.end, s.text) for s in segments_of(Dataset(dataset).episode(VIDEO))]
    assert stored == [(0, 9, "wam grasp plastic_bottle")]
    assert Dataset(dataset).episode(VIDEO).entry.revision == 2
    # reloading shows the other save
    second.click("#reload")
    until(second, "() => document.querySelector('#episode-title').textContent.endsWith('revision 2')")
    assert command_track(second).locator(".seg").inner_text() == "wam grasp plastic_bottle"


def test_pre_labels_accepted_are_stored_as_predicted_accepted(browser: Any, dataset: Path, serve: Any,
                                                               tmp_path: Path) -> None:
    # rows as `rsdata predict` writes them: clips of 4 storage frames every 4, their predicted commands
    rows = [{"id": f"{VIDEO}:{i}-{i + 3}", "episode": VIDEO, "frames": list(range(i, i + 4)), "reference": "",
             "prediction": "wam grasp plastic_bottle" if i < 24 else "wam hold plastic_bottle"} for i in range(0, 44, 4)]
    preds = tmp_path / "preds.jsonl"
    preds.write_text("".join(json.dumps(r) + "\n" for r in rows))
    attach_joints(dataset, VIDEO, write_wam_json(tmp_path / "wam.json", n=500, start_s=0.0))  # and a joint plot
    running = serve(dataset, annotator="carol", predictions=preds)
    page = open_episode(browser, running.page_url())
    enter_episode(page)
    page.locator("#joints").wait_for()
    assert page.locator("#joints").is_visible()
    proposed = page.locator(".track.proposed .seg")
    proposed.first.wait_for()
    assert proposed.count() == 2  # equal neighbours merge: frame numbers 0..24 and 25..44
    assert "2 proposal(s)" in page.text_content("#proposals-status")
    proposed.first.click()
    shot(page, "label-proposals.png")
    page.click("#accept")
    proposed.first.click()
    page.click("#reject")
    assert proposed.count() == 0
    page.click("#save")
    until(page, "() => document.querySelector('#status').textContent.startsWith('saved revision 3')")
    stored = [(s.start, s.end, s.text, s.provenance, s.annotator) for s in segments_of(Dataset(dataset).episode(VIDEO))]
    assert stored == [(0, 24, "wam grasp plastic_bottle", "predicted-accepted", "carol")]


def box_of(locator: Any) -> dict[str, float]:
    """The element's box; the timeline redraws its segments when a check returns, so measure again if it just did."""
    for _ in range(50):
        if (box := locator.bounding_box()) is not None:
            return box
        time.sleep(0.05)
    raise AssertionError(f"{locator} has no box")


def spans(page: Any) -> list[tuple[int, int]]:
    segs = command_track(page).locator(".seg")
    return sorted((int(segs.nth(k).get_attribute("data-start")), int(segs.nth(k).get_attribute("data-end")))
                  for k in range(segs.count()))


def test_timeline_editing_with_mouse_and_keyboard_refuses_overlaps_and_undoes(browser: Any, dataset: Path,
                                                                              serve: Any) -> None:
    running = serve(dataset)
    page = open_episode(browser, running.page_url())
    enter_episode(page)
    # Space plays at the recorded rate, Space again pauses
    page.locator("#timeline").focus()
    page.keyboard.press(" ")
    until(page, "() => Number(document.querySelector('#frame-index').textContent) >= 3")
    page.keyboard.press(" ")
    assert page.text_content("#play") == "▶"
    page.keyboard.press("Home")
    drag_on_track(page, 2, 9)  # frame numbers 2..9
    page.keyboard.type("wam grasp plastic_bottle")
    page.keyboard.press("Escape")
    assert spans(page) == [(2, 9)]
    # resize: drag the right edge from storage frame 9 to 14
    box = box_of(command_track(page))
    seg = box_of(command_track(page).locator(".seg").first)
    x = lambda i: box["x"] + (i + 0.5) / 47 * box["width"]  # noqa: E731
    page.mouse.move(seg["x"] + seg["width"] - 2, seg["y"] + seg["height"] / 2)
    page.mouse.down()
    page.mouse.move(x(14), seg["y"] + seg["height"] / 2, steps=5)
    page.mouse.up()
    assert spans(page) == [(2, 14)]
    # move with the mouse (drag the body two frames right), then with Alt+→
    seg = box_of(command_track(page).locator(".seg").first)
    page.mouse.move(x(8), seg["y"] + seg["height"] / 2)
    page.mouse.down()
    page.mouse.move(x(10), seg["y"] + seg["height"] / 2, steps=5)
    page.mouse.up()
    assert spans(page) == [(4, 16)]
    page.locator("#timeline").focus()
    page.keyboard.press("Alt+ArrowRight")
    assert spans(page) == [(5, 17)]
    # split at the playhead (storage frame 10), merge back, undo the merge, redo it
    page.locator("#scrub").fill("10")
    page.locator("#timeline").focus()
    page.keyboard.press("s")
    assert spans(page) == [(5, 9), (10, 17)]
    command_track(page).locator(".seg").first.click()
    page.keyboard.press("m")
    assert spans(page) == [(5, 17)]
    page.keyboard.press("Control+z")
    assert spans(page) == [(5, 9), (10, 17)]
    page.keyboard.press("Control+Shift+z")
    assert spans(page) == [(5, 17)]
    # a second segment, then dragging it onto the first is refused
    drag_on_track(page, 30, 40)
    page.keyboard.type("wam hold plastic_bottle")
    page.keyboard.press("Escape")
    assert spans(page) == [(5, 17), (31, 41)]
    seg = box_of(command_track(page).locator('.seg[data-start="31"]'))
    page.mouse.move(x(35), seg["y"] + seg["height"] / 2)
    page.mouse.down()
    page.mouse.move(x(20), seg["y"] + seg["height"] / 2, steps=5)
    page.mouse.up()
    assert spans(page) == [(5, 17), (31, 41)]
    assert "refused" in page.text_content("#status") and "overlap" in page.text_content("#status")
    # the [ and ] keys set the selected segment's start and end to the playhead
    page.locator("#scrub").fill("44")
    page.locator("#timeline").focus()
    page.keyboard.press("]")
    assert spans(page) == [(5, 17), (31, 45)]
    assert page.errors == []


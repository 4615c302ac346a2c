"""``formation console`` in a real browser, against the simulated team through the real nodes.

One team serves the whole module (started once, as an operator runs it: every node from its
run script, the controllers as one ``team_controller``): three simulated drones with
flight_sim, mavlink_bridge, the supervisor, spline_smoother, orca_planner and pattern_server,
then ``formation console`` as a process and headless Debian chromium driven by Selenium
(chromedriver from the apt package, no driver download). The tests run in order on that
team: the page lists the drones; take off from the page; a switch picked in the page flies
and the drones move on the page while it does; a refused switch shows the service's reason,
word for word the one ``formation switch`` prints; a second tab sees the same state; hold
stops a switch mid-flight; the emergency button asks first (cancel: nothing happens; confirm:
the team lands). Screenshots go to the module's temporary folder.

The command-line checks (a bad config, a port in use) need neither team nor browser.
"""

import json
import math
import os
from pathlib import Path
import socket
import subprocess
import time
import urllib.error
import urllib.request

import pytest
import yaml

from formation_testing.isolation import free_udp_ports
from formation_testing.processes import ProcessGroup

NAMES = ['drone_0', 'drone_1', 'drone_2']
HOMES = [[1.25, 6.0, 0.0], [3.5, 6.0, 0.0], [5.75, 6.0, 0.0]]
ROOT = Path(os.environ.get('FORMATION_ROOT', '.'))
CHROMIUM, CHROMEDRIVER = '/usr/bin/chromium', '/usr/bin/chromedriver'
#: how close to its goal a drone must end a switch, m (the page shows UWB positions: 0.1 m
#: noise, the supervisor's robust position)
GOAL_TOLERANCE = 0.5


def free_tcp_port():
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def write_config(path, ports):
    path.write_text(yaml.safe_dump({
        'drones': [{'name': n, 'mavlink_url': f'udpout:127.0.0.1:{p}', 'home': h}
                   for n, p, h in zip(NAMES, ports, HOMES)],
        'vehicle': {'radius': 0.75, 'half_height': 1.0, 'safety_margin': 0.25},
        # the load-tolerant timeouts of test_faults (a loaded 2-core machine)
        'parameters': {'rpt_controller': {'pose_timeout': 0.5},
                       'supervisor': {'link_timeout': 1.0, 'controller_timeout': 0.5}},
    }))
    return path


def wait(predicate, timeout, what, step=0.1):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    raise AssertionError(f'timed out after {timeout:g} s waiting for {what}')


# the command line --------------------------------------------------------------------------
def test_bad_config_exits_with_one_line(tmp_path):
    bad = tmp_path / 'team.yaml'
    bad.write_text('drones: 3\n')
    result = subprocess.run(['formation', 'console', '--config', str(bad), '--port',
                             str(free_tcp_port())], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('formation console: error: '), lines
    assert 'drones' in lines[0]


def test_port_in_use_exits_with_one_line(tmp_path):
    config = write_config(tmp_path / 'team.yaml', free_udp_ports(3))
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        result = subprocess.run(['formation', 'console', '--config', str(config), '--port',
                                 str(port)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert lines == [f'formation console: error: cannot serve on 127.0.0.1:{port}: '
                     'Address already in use'], lines


# the team, the console and the browser -----------------------------------------------------
class Team:
    """The node processes, the console process and a headless browser on its page."""

    def __init__(self, directory):
        self.directory = Path(directory)
        self.logs = self.directory / 'logs'
        self.logs.mkdir(parents=True)
        self.shots = self.directory / 'screenshots'
        self.shots.mkdir()
        self.config = write_config(self.directory / 'team.yaml', free_udp_ports(len(NAMES)))
        self.group = ProcessGroup()
        self.processes = {}
        self.driver = None
        self.port = free_tcp_port()
        self.url = f'http://127.0.0.1:{self.port}/'

    def start(self, label, command):
        self.processes[label] = self.group.start(command, log=self.logs / f'{label}.log')

    def start_nodes(self):
        params = str(self.directory / 'params')
        for node in ('flight_sim', 'mavlink_bridge', 'supervisor', 'team_controller',
                     'spline_smoother', 'orca_planner', 'pattern_server'):
            self.start(node, [str(ROOT / 'scripts' / node), str(self.config),
                              '--params-dir', params])
        self.start('console', ['formation', 'console', '--config', str(self.config),
                               '--port', str(self.port)])

    def dead(self):
        return [label for label, p in self.processes.items() if p.poll() is not None]

    def check_alive(self):
        assert not self.dead(), f'{self.dead()} exited; logs in {self.logs}'

    def api_state(self):
        with urllib.request.urlopen(self.url + 'api/state', timeout=5.0) as response:
            return json.loads(response.read())

    def healthy(self):
        self.check_alive()
        try:
            status = self.api_state()['status']
        except (urllib.error.URLError, OSError):
            return False
        return status is not None and status['healthy']

    def open_browser(self):
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for argument in ('--headless=new', '--no-sandbox', '--disable-dev-shm-usage',
                         '--disable-gpu', '--window-size=1500,1300', '--no-first-run',
                         '--disable-extensions', '--disable-background-networking'):
            options.add_argument(argument)
        service = Service(executable_path=CHROMEDRIVER, log_output=str(self.logs /
                                                                       'chromedriver.log'))
        self.driver = webdriver.Chrome(service=service, options=options)
        self.driver.set_page_load_timeout(30)
        self.driver.set_script_timeout(10)
        self.driver.get(self.url)

    def screenshot(self, name):
        path = self.shots / f'{name}.png'
        self.driver.save_screenshot(str(path))
        return path

    def close(self):
        if self.driver is not None:
            try:
                self.driver.quit()
            except Exception:   # a browser already gone must not keep the nodes running
                pass
        try:
            status = self.api_state()['status']
            up = status is None or any(r.get('landed') != 'ground' for r in status['drones'])
        except (urllib.error.URLError, OSError, KeyError, TypeError):
            up = True
        if up:    # a test failed with the team in the air: land it before stopping the nodes
            try:
                subprocess.run(['formation', 'land', '--timeout', '15'], capture_output=True,
                               timeout=40)
            except subprocess.TimeoutExpired:
                pass
        console = self.processes.pop('console', None)
        if console is not None:
            self.group.stop(console, timeout=10.0)
        self.group.stop_all(timeout=20.0)


@pytest.fixture(scope='module')
def team(tmp_path_factory):
    if not (os.access(CHROMIUM, os.X_OK) and os.access(CHROMEDRIVER, os.X_OK)):
        pytest.skip(f'needs {CHROMIUM} and {CHROMEDRIVER} (Debian chromium, chromium-driver: '
                    'make setup installs them when run as root)')
    os.environ.setdefault('SE_OFFLINE', 'true')   # selenium-manager never downloads
    team = Team(tmp_path_factory.mktemp('console'))
    try:
        team.start_nodes()
        wait(lambda: team.check_alive() or _answers(team), 60.0, 'the console to answer')
        team.open_browser()
        wait(team.healthy, 90.0, 'the supervisor to report every drone healthy')
        yield team
    finally:
        team.close()


def _answers(team):
    try:
        team.api_state()
        return True
    except (urllib.error.URLError, OSError):
        return False


# page helpers -------------------------------------------------------------------------------
def page_rows(team):
    """The drone table as {drone: {column class: text}} and the positions shown."""
    return team.driver.execute_script("""
        const rows = {};
        for (const tr of document.querySelectorAll('#drones tbody tr')) {
          const row = {};
          for (const td of tr.children) if (td.className)
            row[td.className.split(' ')[0]] = td.textContent;
          const p = tr.querySelector('td.position');
          row.xyz = p && p.dataset.position ? JSON.parse(p.dataset.position) : null;
          rows[tr.dataset.drone] = row;
        }
        return rows;""")


def history_rows(team):
    """The switch history table, newest first: list of {switch_id, cells}."""
    return team.driver.execute_script("""
        return Array.from(document.querySelectorAll('#history tbody tr')).map(tr => ({
          switch_id: tr.dataset.switchId,
          cells: Array.from(tr.children).map(td => td.textContent)}));""")


def button(team, op):
    return team.driver.find_element('id', f'btn-{op}')


def enabled(team, op):
    return button(team, op).is_enabled()


def result(team):
    element = team.driver.find_element('id', 'result')
    return element.get_attribute('data-op'), element.get_attribute('data-ok'), element.text


def answered(team, op, timeout):
    """Wait until the page shows the answer to ``op``; return (ok, text)."""
    def done():
        shown_op, ok, text = result(team)
        return (shown_op == op and ok in ('true', 'false')) and (ok == 'true', text)
    return wait(done, timeout, f'the answer to {op} on the page')


def set_fields(team, **values):
    """Type into the page's inputs and pick in its select (one browser round trip)."""
    team.driver.execute_script("""
        for (const [id, value] of Object.entries(arguments[0])) {
          const field = document.getElementById(id);
          field.value = String(value);
          field.dispatchEvent(new Event('change'));
        }""", values)


def pick_switch(team, pattern, scale=1.0, tilt=0.0, yaw=0.0):
    wait(lambda: team.driver.execute_script(
        "return Array.from(document.getElementById('pattern').options).map(o => o.value)"
        '.includes(arguments[0]);', pattern), 30.0, f'{pattern} in the picker')
    set_fields(team, pattern=pattern, scale=scale, tilt=tilt, yaw=yaw)
    wait(lambda: enabled(team, 'switch'), 30.0, 'the switch button enabled')
    button(team, 'switch').click()


def airborne_rows(team):
    status = team.api_state()['status']
    return [r for r in status['drones'] if r.get('landed') == 'air' and r.get('accepting')]


# the tests, in order on one team --------------------------------------------------------------
def test_page_loads_and_lists_the_drones(team):
    wait(lambda: set(page_rows(team)) == set(NAMES), 20.0, 'a row per drone')
    rows = wait(lambda: (lambda r: all(v['xyz'] for v in r.values()) and r)(page_rows(team)),
                20.0, 'positions of every drone')
    for name, home in zip(NAMES, HOMES):
        assert math.dist(rows[name]['xyz'][:2], home[:2]) < 0.5, (name, rows[name])
        assert rows[name]['link'] == 'up' and rows[name]['armed'] == 'no'
        assert rows[name]['health'] == 'ok'
    # on the ground: take off is offered, a switch is not (and the page says why)
    wait(lambda: enabled(team, 'takeoff'), 20.0, 'the takeoff button enabled')
    assert not enabled(team, 'switch') and not enabled(team, 'hold')
    assert 'not accepting setpoints' in button(team, 'switch').get_attribute('title')
    assert enabled(team, 'emergency')
    drawn = team.driver.find_elements('css selector', '#top-view .drone')
    assert len(drawn) == len(NAMES)
    team.screenshot('1_loaded')


def test_takeoff_from_the_page(team):
    set_fields(team, height=2)
    button(team, 'takeoff').click()
    ok, text = answered(team, 'takeoff', 120.0)
    assert ok, text
    assert '3 of 3 drones hovering' in text
    wait(lambda: enabled(team, 'switch'), 20.0, 'the switch button enabled once airborne')
    assert not enabled(team, 'takeoff')
    wait(lambda: 'in the air' in button(team, 'takeoff').get_attribute('title'), 10.0,
         'the takeoff button saying the team is in the air')
    assert enabled(team, 'hold') and enabled(team, 'land')


def test_a_switch_picked_in_the_page_flies_and_the_drones_move(team):
    before = {n: r['xyz'] for n, r in page_rows(team).items()}
    pick_switch(team, 'circle', scale=1.0)
    ok, text = answered(team, 'switch', 90.0)
    assert ok, text
    state = team.api_state()
    plan, goals = state['plan'], state['goals']['goals']
    assert plan['pattern'] == 'circle' and set(plan['paths']) == set(NAMES)
    end = plan['start'] + plan['duration']
    # while it flies the page shows the drones moving along the drawn paths
    moved = {n: 0.0 for n in NAMES}
    shot = False
    while time.time() < end + 1.0:
        for name, row in page_rows(team).items():
            if row['xyz']:
                moved[name] = max(moved[name], math.dist(row['xyz'], before[name]))
        if not shot and time.time() > plan['start'] + 0.5 * plan['duration']:
            assert len(team.driver.find_elements('css selector', '#top-view .path')) == 3
            team.screenshot('2_switch_flying')
            shot = True
        time.sleep(0.2)
    assert max(moved.values()) > 0.5, moved
    # it flew: every drone at its goal, the history row says so
    wait(lambda: all(math.dist(r['xyz'], goals[n]) < GOAL_TOLERANCE
                     for n, r in page_rows(team).items()), 20.0, 'every drone at its goal')
    newest = history_rows(team)[0]
    assert newest['switch_id'] == str(plan['switch_id'])
    cells = newest['cells']
    assert cells[1] == 'circle'
    assert float(cells[3]) == pytest.approx(plan['duration'], abs=0.01)
    assert float(cells[4]) == pytest.approx(plan['min_separation'], abs=0.01)
    assert cells[5] == 'done'


def test_a_refused_switch_shows_the_services_reason(team):
    pick_switch(team, 'circle', scale=-1)      # pattern_server refuses a negative scale
    ok, text = answered(team, 'switch', 60.0)
    assert not ok
    message = team.api_state()['events'][-1]['message']
    assert text == f'switch: REFUSED: {message}'
    # word for word what formation switch says (the same service, the same reason)
    assert 'scale must not be negative' in message, message
    cli = subprocess.run(['formation', 'switch', 'circle', '--scale=-1'],
                         capture_output=True, text=True, timeout=60)
    assert cli.returncode == 1
    assert cli.stderr.strip() == f'formation switch: error: refused: {message}'
    team.screenshot('3_refused')
    team.check_alive()


def test_a_second_tab_sees_the_same_state(team):
    driver = team.driver
    first = driver.current_window_handle
    driver.switch_to.new_window('tab')
    try:
        driver.get(team.url)
        wait(lambda: set(page_rows(team)) == set(NAMES), 20.0, 'the rows in the second tab')
        log = wait(lambda: driver.execute_script(
            "const tr = document.querySelector('#events tbody tr');"
            'return tr ? tr.textContent : null;'), 10.0, 'the command log in the second tab')
        assert 'switch circle' in log and 'REFUSED' in log, log
        assert enabled(team, 'switch') and not enabled(team, 'takeoff')
    finally:
        driver.close()     # closing a page stops nothing
        driver.switch_to.window(first)
    assert len(airborne_rows(team)) == len(NAMES)
    team.check_alive()


def test_hold_stops_a_switch_mid_flight(team):
    pick_switch(team, 'rotation')
    ok, text = answered(team, 'switch', 90.0)
    assert ok, text
    plan = team.api_state()['plan']
    end = plan['start'] + plan['duration']
    wait(lambda: time.time() > plan['start'] + 0.25 * plan['duration'], plan['duration'] + 10,
         'the switch under way')
    assert enabled(team, 'hold')
    button(team, 'hold').click()
    ok, text = answered(team, 'hold', 20.0)
    assert ok, text
    assert text.startswith('hold: ok: team hold ')
    hold = team.api_state()['status']['hold']
    assert hold['stamp'] < end, f'the hold came {hold["stamp"] - end:.1f} s after the switch ended'
    held = wait(lambda: (lambda s: s['pattern'] and s['pattern']['held'] and s)(
        team.api_state()['status']), 5.0, 'the plan held')
    assert held['pattern']['switch_id'] == plan['switch_id']
    wait(lambda: history_rows(team)[0]['cells'][5] == 'held', 5.0, 'history: held')
    # held, the team stays up, stops short of its goals, and a new switch is offered again
    goals = team.api_state()['goals']['goals']
    wait(lambda: enabled(team, 'switch'), 10.0, 'the switch button enabled after the hold')
    assert len(airborne_rows(team)) == len(NAMES)
    # still once the stop ramp (stop_time 1 s) and the tracking have settled: the window is
    # timed from the hold's stamp, not from the page's answers, which come late under load
    time.sleep(max(0.0, hold['stamp'] + 2.5 - time.time()))
    first = page_rows(team)
    time.sleep(1.0)
    last = page_rows(team)
    moved = {n: round(math.dist(first[n]['xyz'], last[n]['xyz']), 3) for n in NAMES}
    assert max(moved.values()) < 0.2, \
        f'moved in 1 s from {time.time() - 1.0 - hold["stamp"]:.1f} s after the hold: {moved}'
    short = {n: round(math.dist(last[n]['xyz'], goals[n]), 3) for n in NAMES}
    assert max(short.values()) > 0.3, f'distance to the goals after the hold: {short}'
    team.screenshot('4_held')


def test_the_emergency_button_asks_first(team):
    driver = team.driver
    events = len(team.api_state()['events'])
    button(team, 'emergency').click()
    dialog = driver.find_element('id', 'confirm')
    wait(dialog.is_displayed, 5.0, 'the confirmation')
    team.screenshot('5_confirm')
    driver.find_element('id', 'cancel-emergency').click()
    wait(lambda: not dialog.is_displayed(), 5.0, 'the confirmation closed')
    time.sleep(1.0)
    assert len(team.api_state()['events']) == events      # nothing sent
    assert len(airborne_rows(team)) == len(NAMES)         # nothing landed
    button(team, 'emergency').click()
    wait(dialog.is_displayed, 5.0, 'the confirmation')
    driver.find_element('id', 'confirm-emergency').click()
    ok, text = answered(team, 'emergency', 30.0)
    assert ok, text
    assert 'emergency land' in text and '3 drone(s) landing' in text
    wait(lambda: all(r['landed'] == 'ground' for r in team.api_state()['status']['drones']),
         40.0, 'every drone on the ground')
    wait(lambda: enabled(team, 'takeoff') or not team.api_state()['status']['healthy'], 20.0,
         'the takeoff button enabled again')
    assert not enabled(team, 'land')
    team.check_alive()

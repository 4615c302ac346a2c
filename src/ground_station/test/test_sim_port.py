"""launch.sim_port reads the URL with formation_core.mavlink.parse_url (one URL parser)."""

from ground_station.launch import sim_port
import pytest


@pytest.mark.parametrize('url, port', [('udpin:127.0.0.1:14555', 14555),
                                       ('udpout:127.0.0.1:14600', 14600),
                                       ('udp:0.0.0.0:14700', 14700),
                                       (' udpout:localhost:1 ', 1)])
def test_udp_urls_give_their_port(url, port):
    assert sim_port(url) == port


@pytest.mark.parametrize('url, match', [
    ('tcp:127.0.0.1:5760', 'needs udpout:/udpin:'), ('serial:/dev/ttyACM0', 'needs udpout'),
    ('udpout:127.0.0.1', 'HOST:PORT'), ('udpout:127.0.0.1:0', 'HOST:PORT'),
    ('udpout:127.0.0.1:70000', 'HOST:PORT'), ('ftp:x:1', 'unknown kind'), ('', 'non-empty'),
])
def test_other_urls_are_refused_with_a_reason(url, match):
    with pytest.raises(ValueError, match=match):
        sim_port(url)

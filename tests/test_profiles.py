"""The Fast DDS profile every node loads, and its variant with a longer lease for links that
may drop (`pidoc-hosts`)."""
from xml.etree import ElementTree

from pidoc_ros.ros.flow import PROFILES, PROFILES_NAMESPACE, profiles_with_lease


def settings(path) -> dict[str, str]:
    """Every leaf of a profile file by its path of tags."""
    found = {}

    def walk(element, prefix):
        tag = element.tag.replace(f"{{{PROFILES_NAMESPACE}}}", "")
        name = f"{prefix}/{tag}[{','.join(f'{k}={v}' for k, v in element.attrib.items())}]"
        children = list(element)
        if not children:
            found[name] = (element.text or "").strip()
        for child in children:
            walk(child, name)
    walk(ElementTree.parse(path).getroot(), "")
    return found


LEASE = ("/profiles[]/participant[profile_name=pidoc_ros_participant,is_default_profile=true]"
         "/rtps[]/builtin[]/discovery_config[]/leaseDuration[]/sec[]")


def test_the_profile_gives_a_participant_up_2_s_after_its_last_of_announcements_every_half_s():
    found = settings(PROFILES)
    assert found[LEASE] == "2"
    assert found[LEASE.replace("leaseDuration", "leaseAnnouncement").replace("sec[]", "nanosec[]")
                 ] == "500000000"


def test_the_longer_lease_changes_the_lease_and_nothing_else(tmp_path):
    longer = settings(profiles_with_lease(tmp_path / "fastdds.xml", 20))
    assert longer == {**settings(PROFILES), LEASE: "20"}

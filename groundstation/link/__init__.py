"""The serial link to the robot: the only pyserial importer.

``Link`` opens and supervises the port (handshake, reconnect, reboot
detection) and hands decoded frames over as ``items``; ``LinkStats`` is what
it measured; ``list_serial_ports`` is the ``groundstation ports`` command.
"""

from groundstation.link.items import FramesReceived as FramesReceived
from groundstation.link.items import LinkDown as LinkDown
from groundstation.link.items import LinkItem as LinkItem
from groundstation.link.items import LinkProblem as LinkProblem
from groundstation.link.items import LinkUp as LinkUp
from groundstation.link.items import RobotRebooted as RobotRebooted
from groundstation.link.link import Link as Link
from groundstation.link.link import LinkConfig as LinkConfig
from groundstation.link.port import PortInfo as PortInfo
from groundstation.link.port import list_serial_ports as list_serial_ports
from groundstation.link.stats import LinkState as LinkState
from groundstation.link.stats import LinkStats as LinkStats

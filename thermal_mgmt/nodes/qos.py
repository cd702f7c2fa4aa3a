"""QoS profiles of the graph's topics: data (real time, lock-step), latched, diagnostics."""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Data topics in real time: reliable, keep last 100 (1 s at 100 Hz; nodes use the latest value).
DATA_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
# Lock-step runs as fast as the ring goes, 3500 steps/s with the mechanical law: a writer keeps
# the last `depth` samples for a reader that lags (the recorder), so 100 were 30 ms of slack.
LOCKSTEP_DATA_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                               history=HistoryPolicy.KEEP_LAST,
                               durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAG_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)

# Serialized samples that the nodes of one process published, sent to the bag recorder
# in one message instead of one inter-process message per sample. The composed lockstep
# host's record_tap publishes one every few ms on recorder/samples (reliable, latched
# history: ilc_motion_common.qos.SAMPLE_BATCH). Packing and unpacking rules:
# ilc_motion_common.sample_batch.
#
# Sample i (0 <= i < len(stamp_ns)) was published on topic topics[topic_index[i]] at
# stamp_ns[i]; its CDR bytes are data[offset_i : offset_i + size[i]], where offset_i is
# the sum of size[0 .. i-1]. The four per-sample arrays have the same length and the
# sizes add up to len(data).

string[] topics        # resolved topic names the samples of this batch were published on
uint8[] topic_index    # per sample: index into topics
int64[] stamp_ns       # per sample: publish time [ns since the epoch, system clock]
uint32[] size          # per sample: length of its CDR bytes in data [bytes]
uint8[] data           # the samples' CDR bytes (with their 4-byte encapsulation), in order

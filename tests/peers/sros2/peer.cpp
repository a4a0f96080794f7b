// The secure peer of tests/security.rs: a Fast DDS 2.x publisher or
// subscriber (Debian 12: libfastrtps 2.9.1, libfastcdr 1.0.26, built with
// DDS Security's builtin plugins) that speaks ROS 2's wire format, with
// DDS Security from an SROS2 enclave directory. tests/setup-ros builds it
// (g++ -std=c++17 peer.cpp -lfastrtps -lfastcdr) into target/sros2-peer.
//
//   peer pub|sub [--enclave DIR] [--count N] [--timeout SEC] [--topic rt/torque_command]
//                [--type float64|string|raw:TYPE] [--domain D] [--period-ms MS] [--value V]
//                [--idle SEC]
//
// --type float64: std_msgs::msg::dds_::Float64_  (one double; payload 4+8 = 12 bytes)
// --type string : std_msgs::msg::dds_::String_   (payload 4+4+len+1, e.g. 11 bytes for "ab")
// --type raw:T  : any type T, subscribe only: each sample's serialized payload in hex
// sub prints "recv <value>" (raw: "recv_hex <hex>") per sample and "received <n>" at the
// end; exit 0 iff n >= count, 4 if --idle SEC passed with no sample (since the start or the
// last sample).
// pub prints "matched <k>" and "sent <n>"; it publishes --count samples once matched
// (or after --timeout without a match): float64 --value V if given, else 1.5 i.
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastcdr/Cdr.h>
#include <fastcdr/FastBuffer.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

using namespace eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::InstanceHandle_t;
using eprosima::fastrtps::rtps::SerializedPayload_t;

struct Sample {
  double d = 0;
  std::string s;
  std::vector<unsigned char> raw;
};

// Hand-written type support: what fastddsgen would generate, minus the generated struct.
class RosType : public TopicDataType {
 public:
  RosType(bool is_string, const std::string& raw_name)
      : is_string_(is_string), raw_(!raw_name.empty()) {
    setName(raw_ ? raw_name.c_str()
                 : is_string ? "std_msgs::msg::dds_::String_" : "std_msgs::msg::dds_::Float64_");
    m_typeSize = raw_ ? 65536 : is_string ? 4 + 4 + 4096 : 4 + 8;  // max payload incl. encapsulation
    m_isGetKeyDefined = false;  // keyless (ROS messages have no @key)
  }
  bool serialize(void* data, SerializedPayload_t* payload) override {
    if (raw_) return false;
    auto* p = static_cast<Sample*>(data);
    eprosima::fastcdr::FastBuffer fb(reinterpret_cast<char*>(payload->data), payload->max_size);
    eprosima::fastcdr::Cdr ser(fb, eprosima::fastcdr::Cdr::DEFAULT_ENDIAN,
                               eprosima::fastcdr::Cdr::DDS_CDR);
    payload->encapsulation = ser.endianness() == eprosima::fastcdr::Cdr::BIG_ENDIANNESS
                                 ? CDR_BE : CDR_LE;
    try {
      ser.serialize_encapsulation();
      if (is_string_) ser << p->s; else ser << p->d;
    } catch (eprosima::fastcdr::exception::Exception&) {
      return false;
    }
    payload->length = static_cast<uint32_t>(ser.getSerializedDataLength());
    return true;
  }
  bool deserialize(SerializedPayload_t* payload, void* data) override {
    auto* p = static_cast<Sample*>(data);
    if (raw_) {
      p->raw.assign(payload->data, payload->data + payload->length);
      return true;
    }
    eprosima::fastcdr::FastBuffer fb(reinterpret_cast<char*>(payload->data), payload->length);
    eprosima::fastcdr::Cdr deser(fb, eprosima::fastcdr::Cdr::DEFAULT_ENDIAN,
                                 eprosima::fastcdr::Cdr::DDS_CDR);
    try {
      deser.read_encapsulation();
      payload->encapsulation = deser.endianness() == eprosima::fastcdr::Cdr::BIG_ENDIANNESS
                                   ? CDR_BE : CDR_LE;
      if (is_string_) deser >> p->s; else deser >> p->d;
    } catch (eprosima::fastcdr::exception::Exception&) {
      return false;
    }
    return true;
  }
  std::function<uint32_t()> getSerializedSizeProvider(void* data) override {
    auto* p = static_cast<Sample*>(data);
    bool str = is_string_, raw = raw_;
    return [p, str, raw]() -> uint32_t {
      if (raw) return static_cast<uint32_t>(p->raw.size());
      return str ? 4 + 4 + static_cast<uint32_t>(p->s.size()) + 1 : 4 + 8;
    };
  }
  void* createData() override { return new Sample(); }
  void deleteData(void* data) override { delete static_cast<Sample*>(data); }
  bool getKey(void*, InstanceHandle_t*, bool) override { return false; }

 private:
  bool is_string_;
  bool raw_;
};

static std::atomic<int> g_received{0};
static std::atomic<int> g_matched{0};

class ReaderListener : public DataReaderListener {
 public:
  ReaderListener(bool is_string, bool raw) : is_string_(is_string), raw_(raw) {}
  void on_data_available(DataReader* reader) override {
    Sample s;
    SampleInfo info;
    while (reader->take_next_sample(&s, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      ++g_received;
      if (raw_) {
        std::printf("recv_hex ");
        for (unsigned char c : s.raw) std::printf("%02x", c);
        std::printf("\n");
      } else if (is_string_) std::printf("recv '%s'\n", s.s.c_str());
      else std::printf("recv %.3f\n", s.d);
      std::fflush(stdout);
    }
  }
  void on_subscription_matched(DataReader*, const SubscriptionMatchedStatus& st) override {
    g_matched = st.current_count;
    std::printf("matched %d\n", st.current_count);
    std::fflush(stdout);
  }
  bool is_string_;
  bool raw_;
};

class WriterListener : public DataWriterListener {
 public:
  void on_publication_matched(DataWriter*, const PublicationMatchedStatus& st) override {
    g_matched = st.current_count;
    std::printf("matched %d\n", st.current_count);
    std::fflush(stdout);
  }
};

static void add_security(DomainParticipantQos& qos, const std::string& dir) {
  auto& props = qos.properties().properties();
  auto f = [&](const char* name) { return "file://" + dir + "/" + name; };
  props.emplace_back("dds.sec.auth.plugin", "builtin.PKI-DH");
  props.emplace_back("dds.sec.auth.builtin.PKI-DH.identity_ca", f("identity_ca.cert.pem"));
  props.emplace_back("dds.sec.auth.builtin.PKI-DH.identity_certificate", f("cert.pem"));
  props.emplace_back("dds.sec.auth.builtin.PKI-DH.private_key", f("key.pem"));
  props.emplace_back("dds.sec.access.plugin", "builtin.Access-Permissions");
  props.emplace_back("dds.sec.access.builtin.Access-Permissions.permissions_ca",
                     f("permissions_ca.cert.pem"));
  props.emplace_back("dds.sec.access.builtin.Access-Permissions.governance", f("governance.p7s"));
  props.emplace_back("dds.sec.access.builtin.Access-Permissions.permissions",
                     f("permissions.p7s"));
  props.emplace_back("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
}

int main(int argc, char** argv) {
  static char line[1 << 16];
  std::setvbuf(stdout, line, _IOLBF, sizeof line);  // whole lines out at once: the tests kill the peer
  if (argc < 2 || (std::strcmp(argv[1], "pub") && std::strcmp(argv[1], "sub"))) {
    std::fprintf(stderr, "usage: %s pub|sub [--enclave DIR] [--count N] [--timeout SEC] "
                 "[--topic T] [--type float64|string] [--domain D] [--period-ms MS]\n", argv[0]);
    return 2;
  }
  bool pub = !std::strcmp(argv[1], "pub");
  std::string enclave, topic_name = "rt/torque_command", type = "float64";
  int count = 10, timeout = 20, domain = 0, period_ms = 100;
  int idle = 0;  // sub: give up (exit 4) after this many s without a sample
  bool have_value = false;
  double value = 0;
  for (int i = 2; i + 1 < argc; i += 2) {
    std::string a = argv[i], v = argv[i + 1];
    if (a == "--enclave") enclave = v;
    else if (a == "--count") count = std::stoi(v);
    else if (a == "--timeout") timeout = std::stoi(v);
    else if (a == "--topic") topic_name = v;
    else if (a == "--type") type = v;
    else if (a == "--domain") domain = std::stoi(v);
    else if (a == "--period-ms") period_ms = std::stoi(v);
    else if (a == "--value") { have_value = true; value = std::stod(v); }
    else if (a == "--idle") idle = std::stoi(v);
    else { std::fprintf(stderr, "unknown option %s\n", a.c_str()); return 2; }
  }
  bool is_string = type == "string";
  std::string raw_name = type.rfind("raw:", 0) == 0 ? type.substr(4) : "";
  if (pub && !raw_name.empty()) { std::fprintf(stderr, "raw types are for sub only\n"); return 2; }

  DomainParticipantQos pqos = PARTICIPANT_QOS_DEFAULT;
  pqos.name(pub ? "cpp_pub" : "cpp_sub");
  if (!enclave.empty()) add_security(pqos, enclave);
  // UDPv4 only: Fast DDS's shared-memory transport lives in /dev/shm, which a network
  // namespace does not isolate, and 2.9 and 2.14 SHM segments are mutually incompatible.
  pqos.transport().use_builtin_transports = false;
  pqos.transport().user_transports.push_back(
      std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>());
  DomainParticipant* participant =
      DomainParticipantFactory::get_instance()->create_participant(domain, pqos);
  if (!participant) {
    std::fprintf(stderr, "create_participant failed\n");
    return 3;
  }
  std::printf("participant up (%s)\n", enclave.empty() ? "unsecured" : enclave.c_str());
  TypeSupport ts(new RosType(is_string, raw_name));
  ts.register_type(participant);
  Topic* topic = participant->create_topic(topic_name, ts.get_type_name(), TOPIC_QOS_DEFAULT);
  if (!topic) { std::fprintf(stderr, "create_topic failed\n"); return 3; }

  auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(timeout);
  int rc = 0;
  if (pub) {
    Publisher* publisher = participant->create_publisher(PUBLISHER_QOS_DEFAULT);
    DataWriterQos wq = DATAWRITER_QOS_DEFAULT;
    wq.reliability().kind = RELIABLE_RELIABILITY_QOS;
    wq.history().kind = KEEP_LAST_HISTORY_QOS;
    wq.history().depth = 10;
    WriterListener wl;
    DataWriter* writer = publisher->create_datawriter(topic, wq, &wl);
    if (!writer) { std::fprintf(stderr, "create_datawriter failed\n"); return 3; }
    while (g_matched == 0 && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    if (g_matched == 0) std::printf("no match before timeout; publishing anyway\n");
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    int sent = 0;
    for (int i = 0; i < count; ++i) {
      Sample s;
      s.d = have_value ? value : 1.5 * i;
      s.s = std::string(i % 5 + 1, 'a' + i % 26);  // lengths 1..5: payloads 10..14 bytes
      if (writer->write(&s)) ++sent;
      std::this_thread::sleep_for(std::chrono::milliseconds(period_ms));
    }
    std::printf("sent %d\n", sent);
    std::this_thread::sleep_for(std::chrono::seconds(1));
    publisher->delete_datawriter(writer);
    participant->delete_publisher(publisher);
  } else {
    Subscriber* subscriber = participant->create_subscriber(SUBSCRIBER_QOS_DEFAULT);
    DataReaderQos rq = DATAREADER_QOS_DEFAULT;
    rq.reliability().kind = RELIABLE_RELIABILITY_QOS;
    rq.history().kind = KEEP_LAST_HISTORY_QOS;
    rq.history().depth = 10;
    ReaderListener rl(is_string, !raw_name.empty());
    DataReader* reader = subscriber->create_datareader(topic, rq, &rl);
    if (!reader) { std::fprintf(stderr, "create_datareader failed\n"); return 3; }
    bool gave_up = false;
    int seen = 0;
    auto last = std::chrono::steady_clock::now();
    while (g_received < count && std::chrono::steady_clock::now() < deadline) {
      auto now = std::chrono::steady_clock::now();
      if (g_received != seen) {
        seen = g_received;
        last = now;
      } else if (idle > 0 && now - last > std::chrono::seconds(idle)) {
        gave_up = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    std::printf("received %d\n", g_received.load());
    rc = gave_up ? 4 : g_received >= count ? 0 : 1;
    subscriber->delete_datareader(reader);
    participant->delete_subscriber(subscriber);
  }
  participant->delete_topic(topic);
  DomainParticipantFactory::get_instance()->delete_participant(participant);
  std::fflush(stdout);
  return rc;
}

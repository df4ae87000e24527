/* cyclone_progress.c: a progress estimator written against Cyclone DDS (another vendor than the
 * project's Fast DDS), with types that Cyclone's idlc generated from idl/ttvla.idl. It proves the
 * topic contract is vendor-neutral (docs/PROGRESS.md): run as `ttvla eval --estimator external`'s
 * estimator, it replaces ttvla-reward for the learner, and it reads the episode statuses.
 *
 *   ttvla-cyclone-progress [--episodes N]
 *
 * Domain and partition come from TTVLA_DOMAIN and TTVLA_PARTITION, as for every ttvla process.
 * Each observation gets one Progress whose estimate rises with the step (a toy estimator: the
 * point is the contract, not the reward). Prints "ready" once its endpoints exist, one line
 * "status EPISODE STATE STEP SUCCESS REASON" per episode status, and on exit "progress N" (samples
 * written); exits after N finished or failed episodes (0 = until SIGTERM or SIGINT). */
#include <dds/dds.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ttvla.h"

static volatile sig_atomic_t stop_requested = 0;
static void on_signal(int sig) {
  (void)sig;
  stop_requested = 1;
}

static const char* state_name(ttvla_msg_EpisodeState s) {
  switch (s) {
    case ttvla_msg_PENDING: return "PENDING";
    case ttvla_msg_RUNNING: return "RUNNING";
    case ttvla_msg_FINISHED: return "FINISHED";
    case ttvla_msg_FAILED: return "FAILED";
  }
  return "UNKNOWN";
}

/* Exits with the call's name and Cyclone's reason when an entity could not be made. */
static dds_entity_t check(dds_entity_t e, const char* what) {
  if (e < 0) {
    fprintf(stderr, "ttvla-cyclone-progress: %s failed: %s\n", what, dds_strretcode(-e));
    exit(1);
  }
  return e;
}

int main(int argc, char** argv) {
  long episodes_to_see = 0;
  for (int i = 1; i < argc; ++i) {
    if (strcmp(argv[i], "--episodes") == 0 && i + 1 < argc) {
      char* end = NULL;
      episodes_to_see = strtol(argv[++i], &end, 10);
      if (*end != '\0' || episodes_to_see < 0) {
        fprintf(stderr, "ttvla-cyclone-progress: --episodes '%s' is not a count\n", argv[i]);
        return 2;
      }
    } else {
      fprintf(stderr, "usage: ttvla-cyclone-progress [--episodes N]\n");
      return 2;
    }
  }
  const char* domain_text = getenv("TTVLA_DOMAIN");
  const char* partition = getenv("TTVLA_PARTITION");
  const dds_domainid_t domain = domain_text ? (dds_domainid_t)atoi(domain_text) : 0;
  signal(SIGTERM, on_signal);
  signal(SIGINT, on_signal);

  const dds_entity_t participant = check(dds_create_participant(domain, NULL, NULL), "dds_create_participant");
  /* The QoS of deploy/ttvla_profiles.xml that matter for matching: RELIABLE, VOLATILE, KEEP_LAST;
   * the partition when one is set. */
  dds_qos_t* qos = dds_create_qos();
  if (partition && partition[0] != '\0') dds_qset_partition1(qos, partition);
  const dds_entity_t publisher = check(dds_create_publisher(participant, qos, NULL), "dds_create_publisher");
  const dds_entity_t subscriber = check(dds_create_subscriber(participant, qos, NULL), "dds_create_subscriber");
  dds_delete_qos(qos);
  qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_durability(qos, DDS_DURABILITY_VOLATILE);
  dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, 32);

  const dds_entity_t observation_topic = check(
      dds_create_topic(participant, &ttvla_msg_Observation_desc, "ttvla/observation", NULL, NULL), "topic observation");
  const dds_entity_t progress_topic =
      check(dds_create_topic(participant, &ttvla_msg_Progress_desc, "ttvla/progress", NULL, NULL), "topic progress");
  const dds_entity_t status_topic = check(
      dds_create_topic(participant, &ttvla_msg_EpisodeStatus_desc, "ttvla/episode_status", NULL, NULL), "topic status");
  const dds_entity_t observations = check(dds_create_reader(subscriber, observation_topic, qos, NULL), "reader observation");
  const dds_entity_t statuses = check(dds_create_reader(subscriber, status_topic, qos, NULL), "reader status");
  const dds_entity_t progress = check(dds_create_writer(publisher, progress_topic, qos, NULL), "writer progress");
  dds_delete_qos(qos);

  /* Block on both readers; no polling. */
  const dds_entity_t waitset = check(dds_create_waitset(participant), "dds_create_waitset");
  const dds_entity_t observation_ready =
      check(dds_create_readcondition(observations, DDS_ANY_STATE), "readcondition observation");
  const dds_entity_t status_ready = check(dds_create_readcondition(statuses, DDS_ANY_STATE), "readcondition status");
  dds_waitset_attach(waitset, observation_ready, observation_ready);
  dds_waitset_attach(waitset, status_ready, status_ready);
  printf("ready\n");
  fflush(stdout);

  long written = 0, ended = 0, rejected = 0;
  while (!stop_requested && (episodes_to_see == 0 || ended < episodes_to_see)) {
    if (dds_waitset_wait(waitset, NULL, 0, DDS_MSECS(200)) < 0) break;
    for (;;) {
      void* samples[1] = {NULL};
      dds_sample_info_t info[1];
      const dds_return_t n = dds_take(observations, samples, info, 1, 1);  /* loaned: no copy of the frame */
      if (n <= 0) break;
      const ttvla_msg_Observation* o = samples[0];
      if (info[0].valid_data) {
        if (o->schema_version != ttvla_msg_CURRENT_SCHEMA_VERSION) {
          ++rejected;
        } else {
          ttvla_msg_Progress p;
          memset(&p, 0, sizeof p);
          p.schema_version = ttvla_msg_CURRENT_SCHEMA_VERSION;
          p.episode_id = o->episode_id;
          p.step = o->step;
          p.estimate = (float)o->step / ((float)o->step + 20.0f);
          strncpy(p.estimator, "cyclone", sizeof p.estimator - 1);
          if (dds_write(progress, &p) == DDS_RETCODE_OK) ++written;
        }
      }
      dds_return_loan(observations, samples, n);
    }
    for (;;) {
      ttvla_msg_EpisodeStatus s;
      void* samples[1] = {&s};
      dds_sample_info_t info[1];
      memset(&s, 0, sizeof s);
      const dds_return_t n = dds_take(statuses, samples, info, 1, 1);
      if (n <= 0) break;
      if (!info[0].valid_data || s.schema_version != ttvla_msg_CURRENT_SCHEMA_VERSION) continue;
      printf("status %llu %s %u %d %s\n", (unsigned long long)s.episode_id, state_name(s.state), s.step,
             s.success ? 1 : 0, s.reason);
      fflush(stdout);
      if (s.state == ttvla_msg_FINISHED || s.state == ttvla_msg_FAILED) ++ended;
    }
  }
  printf("progress %ld (rejected %ld observations of another schema version)\n", written, rejected);
  fflush(stdout);
  dds_delete(participant);
  return 0;
}

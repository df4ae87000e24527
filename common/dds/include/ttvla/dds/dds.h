// Everything of ttvla_dds in one include: topic contract, participant, endpoints, validators, domain leases,
// shared-memory hygiene and the latency benchmark core.
#pragma once

#include <ttvla/dds/domain_lease.h>
#include <ttvla/dds/endpoint.h>
#include <ttvla/dds/latency.h>
#include <ttvla/dds/participant.h>
#include <ttvla/dds/shm.h>
#include <ttvla/dds/topics.h>
#include <ttvla/dds/validate.h>

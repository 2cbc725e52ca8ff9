#pragma once
// Test support: a fresh, empty database on the suite's PostgreSQL server (the ctest fixture
// "postgres", tests/support/postgres_cluster.sh), so every test starts from nothing.

#include <unistd.h>

#include <fstream>
#include <random>
#include <stdexcept>
#include <string>

#include "tests/support/run_process.h"

namespace p3d::testing {

inline std::string fresh_postgres_database() {
  std::ifstream in(P3D_POSTGRES_STATE);
  std::string dir, admin_url;
  std::getline(in, dir);
  std::getline(in, admin_url);
  if (admin_url.empty()) {
    throw std::runtime_error(
        "no test PostgreSQL server: run this test through ctest (fixture "
        "postgres, tests/support/postgres_cluster.sh)");
  }
  const std::string name =
      "t" + std::to_string(getpid()) + "_" + std::to_string(std::random_device{}() % 1000000);
  const ProcessResult made =
      run_process("psql '" + admin_url + "' -qc 'CREATE DATABASE " + name + "'");
  if (made.status != 0) throw std::runtime_error("CREATE DATABASE failed: " + made.output);
  return "postgresql:///" + name + "?host=" + dir + "&user=p3d";
}

}  // namespace p3d::testing

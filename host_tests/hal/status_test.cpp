// Status / ErrorInfo: messages name the path and the errno text; errno maps to distinct statuses.
#include "ahrs/hal/status.hpp"

#include <gtest/gtest.h>

#include <cerrno>
#include <cstring>
#include <string>

namespace {

using ahrs::hal::ErrorInfo;
using ahrs::hal::Status;

TEST(ErrorInfo, MessageNamesWhatPathAndErrnoText) {
  ErrorInfo e;
  EXPECT_EQ(e.set(Status::NotFound, "I2C open", "/dev/i2c-99", ENOENT), Status::NotFound);
  EXPECT_EQ(e.status, Status::NotFound);
  EXPECT_EQ(e.errno_value, ENOENT);
  EXPECT_EQ(std::string(e.message), "I2C open /dev/i2c-99: " + std::string(std::strerror(ENOENT)) + " (errno 2)");
}

TEST(ErrorInfo, DetailWithoutErrno) {
  ErrorInfo e;
  e.set(Status::InvalidArgument, "SPI config speed", "(config_hz)", 0, "too fast");
  EXPECT_EQ(std::string(e.message), "SPI config speed (config_hz): too fast");
  EXPECT_EQ(e.errno_value, 0);
  e.clear();
  EXPECT_EQ(e.status, Status::Ok);
  EXPECT_EQ(e.message[0], '\0');
}

TEST(ErrorInfo, LongMessagesAreTruncatedAndTerminated) {
  ErrorInfo e;
  const std::string longpath(400, 'x');
  e.set(Status::IoError, "open", longpath, EIO);
  EXPECT_EQ(std::strlen(e.message), sizeof e.message - 1);
}

TEST(Status, ErrnoMapsToDistinctStatuses) {
  using ahrs::hal::status_from_errno;
  EXPECT_EQ(status_from_errno(ENOENT), Status::NotFound);
  EXPECT_EQ(status_from_errno(EACCES), Status::PermissionDenied);
  EXPECT_EQ(status_from_errno(EISDIR), Status::WrongDevice);
  EXPECT_EQ(status_from_errno(ENOTTY), Status::WrongDevice);
  EXPECT_EQ(status_from_errno(EIO), Status::BusError);
  EXPECT_EQ(status_from_errno(EREMOTEIO), Status::Nack);
  EXPECT_EQ(status_from_errno(EPIPE), Status::Disconnected);
  EXPECT_EQ(status_from_errno(ENOSPC), Status::IoError);
}

TEST(Status, NoDataAndTimeoutAreTransientFailuresAreNot) {
  using ahrs::hal::is_transient;
  EXPECT_TRUE(is_transient(Status::NoData));
  EXPECT_TRUE(is_transient(Status::Timeout));
  EXPECT_TRUE(is_transient(Status::ShortWrite));
  for (Status s : {Status::Ok, Status::Disconnected, Status::BusError, Status::Nack, Status::NotFound,
                   Status::PermissionDenied, Status::WrongDevice, Status::InvalidArgument, Status::Unsupported,
                   Status::IoError}) {
    EXPECT_FALSE(is_transient(s)) << ahrs::hal::to_string(s);
  }
  EXPECT_NE(ahrs::hal::to_string(Status::NoData), ahrs::hal::to_string(Status::BusError));
}

}  // namespace

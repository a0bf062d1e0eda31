//! Comparing two flights: each one's frames as the telemetry route serves them (stored,
//! or so far while it runs here), the positions set against each other by
//! [`crate::flight::compare_frames`].

use super::Service;
use super::error::{ServiceError, ServiceResult};
use crate::flight::{CompareError, Frame, PathComparison, SpecError};
use crate::store::{FlightRecord, FlightStatus};

/// Two flights compared.
#[derive(Clone, Debug)]
pub struct ComparedFlights {
    /// The figures.
    pub comparison: PathComparison,
    /// The first flight's status when read.
    pub status: FlightStatus,
    /// The other flight's status when read.
    pub with_status: FlightStatus,
}

/// The 409 for a flight without frames to compare.
fn no_frames(rec: &FlightRecord) -> ServiceError {
    let id = &rec.id;
    let status = rec.status.as_str();
    ServiceError::Conflict(if rec.status.is_finished() {
        format!("flight {id} ({status}) has no telemetry to compare")
    } else {
        format!("flight {id} is {status} and has no telemetry yet; compare it once it has frames")
    })
}

impl Service {
    /// Compare flight `id` (A) with flight `with` (B) over their common span. Unknown ids
    /// are [`ServiceError::NotFound`] (naming the id that is unknown); a flight with no
    /// frames is [`ServiceError::Conflict`]; flights that share fewer than two samples of
    /// time are invalid, naming `with` and giving both spans.
    pub async fn compare_flights(&self, id: &str, with: &str) -> ServiceResult<ComparedFlights> {
        let a = self.flight(id).await?;
        let b = self.flight(with).await?;
        let frames_a = self.frames_of(&a).await?;
        if frames_a.is_empty() {
            return Err(no_frames(&a));
        }
        let frames_b = self.frames_of(&b).await?;
        if frames_b.is_empty() {
            return Err(no_frames(&b));
        }
        let (status, with_status) = (a.status, b.status);
        let comparison = self
            .compute(false, move || compared(&a, &frames_a, &b, &frames_b))
            .await?;
        Ok(ComparedFlights {
            comparison,
            status,
            with_status,
        })
    }
}

/// The comparison of two flights' frames, its errors in the service's terms.
fn compared(
    a: &FlightRecord,
    frames_a: &[Frame],
    b: &FlightRecord,
    frames_b: &[Frame],
) -> ServiceResult<PathComparison> {
    crate::flight::compare_frames(frames_a, frames_b).map_err(|e| match e {
        CompareError::NoSamples(crate::flight::PathSide::A) => ServiceError::Conflict(format!(
            "flight {} has no frame with a finite time and position to compare",
            a.id
        )),
        CompareError::NoSamples(crate::flight::PathSide::B) => ServiceError::Conflict(format!(
            "flight {} has no frame with a finite time and position to compare",
            b.id
        )),
        CompareError::NoCommonSpan {
            a: sa,
            b: sb,
            step_s,
        } => SpecError::combination(
            "with",
            format!(
                "flight {} spans t = [{}, {}] s and flight {} spans t = [{}, {}] s: they \
                 have no common span of two samples {step_s} s apart to compare",
                a.id, sa[0], sa[1], b.id, sb[0], sb[1]
            ),
        )
        .into(),
        CompareError::TooLong { .. } => SpecError::combination("with", e.to_string()).into(),
        CompareError::Settings(_) => ServiceError::internal("comparing flights", e),
    })
}
